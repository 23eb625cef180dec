#include "irdecode.h"

#include "camera.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "avr_ioport.h"
#include "sim_cycle_timers.h"
#include "sim_io.h"
#include "firmware_facts.h"
#include "sim.h"

#define IR_MAX_ENTRIES 32

static struct {
	avr_irq_t *irq;
	int level;
	double table_us[IR_MAX_ENTRIES];
	int table_len;
	double tolerance_pct, tolerance_us;
	uint64_t mark_gap, frame_gap, repeat_window; /* cycles */
	/* the mark being received */
	int in_mark;
	uint64_t first_edge, last_edge, edges;
	/* the frame being assembled: durations alternate mark, space, mark, ... */
	double durations_us[IR_MAX_ENTRIES];
	double carrier_sum_hz; /* the carrier of the longest mark so far */
	int carrier_marks;     /* that mark's edge count */
	int count;
	uint64_t last_mark_end;
	uint64_t last_frame_end;
	int have_frame;
	int burst, frames_per_shutter;
} ir;

static double cycles_to_us(uint64_t c)
{
	return (double)c * 1e6 / (double)sim.avr->frequency;
}

static void format_durations(char *out, size_t size, const double *values, int n)
{
	size_t used = 0;
	out[0] = 0;
	for (int i = 0; i < n && used < size; i++)
		used += snprintf(out + used, size - used, "%s%.2f", i ? "," : "", values[i]);
}

static void finish_frame(int complete)
{
	char durations[512], errors[512];
	double err[IR_MAX_ENTRIES];
	int valid = complete && ir.count == ir.table_len;
	for (int i = 0; i < ir.count; i++) {
		err[i] = i < ir.table_len ? ir.durations_us[i] - ir.table_us[i] : 0;
		double allowed = fmax(ir.table_us[i] * ir.tolerance_pct / 100.0, ir.tolerance_us);
		if (i >= ir.table_len || fabs(err[i]) > allowed)
			valid = 0;
	}
	format_durations(durations, sizeof durations, ir.durations_us, ir.count);
	format_durations(errors, sizeof errors, err, ir.count);
	double carrier = ir.carrier_marks ? ir.carrier_sum_hz : 0;
	if (!valid) {
		event_emit("ir_invalid", "\"durations_us\":[%s],\"carrier_hz\":%.1f", durations, carrier);
	} else {
		/* The firmware repeats each frame (M241 R); a repeat follows its first
		 * frame closely, and one shutter event stands for the whole burst. */
		int repeat = ir.have_frame && ir.burst < ir.frames_per_shutter &&
			     ir.last_mark_end - ir.last_frame_end < ir.repeat_window;
		if (repeat) {
			ir.burst++;
		} else {
			sim.shutters++;
			ir.burst = 1;
		}
		event_emit(repeat ? "ir_frame" : "shutter",
			   "\"count\":%llu,\"repeat\":%s,\"durations_us\":[%s],\"errors_us\":[%s],\"carrier_hz\":%.1f",
			   (unsigned long long)sim.shutters, repeat ? "true" : "false", durations, errors, carrier);
		if (!repeat)
			camera_trigger(); /* the camera acts on the first frame it decodes */
		ir.last_frame_end = ir.last_mark_end;
		ir.have_frame = 1;
	}
	ir.count = 0;
	ir.carrier_sum_hz = 0;
	ir.carrier_marks = 0;
}

static avr_cycle_count_t frame_timeout(avr_t *avr, avr_cycle_count_t when, void *param)
{
	if (ir.count)
		finish_frame(0);
	return 0;
}

static avr_cycle_count_t mark_timeout(avr_t *avr, avr_cycle_count_t when, void *param)
{
	if (!ir.in_mark)
		return 0;
	ir.in_mark = 0;
	uint64_t half_period = ir.edges > 1 ? (ir.last_edge - ir.first_edge) / (ir.edges - 1) : 0;
	uint64_t end = ir.last_edge + half_period;
	if (ir.count < IR_MAX_ENTRIES)
		ir.durations_us[ir.count++] = cycles_to_us(end - ir.first_edge);
	/* The carrier is measured on the frame's longest mark: the edges where the gate
	 * opens and closes are off the carrier's grid, and count least there. */
	if (ir.edges > 1 && (int)ir.edges > ir.carrier_marks) {
		ir.carrier_sum_hz = (double)(ir.edges - 1) / 2.0 / (cycles_to_us(ir.last_edge - ir.first_edge) * 1e-6);
		ir.carrier_marks = (int)ir.edges;
	}
	ir.last_mark_end = end;
	if (ir.count >= ir.table_len)
		finish_frame(1);
	else
		avr_cycle_timer_register(sim.avr, ir.frame_gap, frame_timeout, NULL);
	return 0;
}

static void on_ir(avr_irq_t *irq, uint32_t value, void *param)
{
	int level = value ? 1 : 0;
	if (level == ir.level)
		return;
	ir.level = level;
	uint64_t now = sim.avr->cycle;
	if (!ir.in_mark) {
		if (ir.count) {
			uint64_t space = now - ir.last_mark_end;
			if (space > ir.frame_gap) {
				finish_frame(0);
			} else if (ir.count < IR_MAX_ENTRIES) {
				ir.durations_us[ir.count++] = cycles_to_us(space);
			}
		}
		avr_cycle_timer_cancel(sim.avr, frame_timeout, NULL);
		ir.in_mark = 1;
		ir.first_edge = now;
		ir.edges = 0;
	}
	ir.last_edge = now;
	ir.edges++;
	avr_cycle_timer_register(sim.avr, ir.mark_gap, mark_timeout, NULL);
}

int irdecode_init(void)
{
	char port;
	int bit;
	memset(&ir, 0, sizeof ir);
	if (config_pin(&sim.config, "ir.pin", &port, &bit) < 0)
		return 0; /* no IR LED on this rig */
	ir.irq = avr_io_getirq(sim.avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit);
	const char *table = config_str(&sim.config, "ir.table_us", FIRMWARE_IR_TABLE_US);
	char *copy = strdup(table), *save = NULL;
	for (char *tok = strtok_r(copy, ",", &save); tok && ir.table_len < IR_MAX_ENTRIES;
	     tok = strtok_r(NULL, ",", &save))
		ir.table_us[ir.table_len++] = atof(tok);
	free(copy);
	if (ir.table_len == 0 || ir.table_len % 2 == 0) {
		fprintf(stderr, "btfrig-simavr: setting ir.table_us: need an odd number of durations (mark first and last)\n");
		return -1;
	}
	uint64_t per_us = sim.avr->frequency / 1000000;
	ir.tolerance_pct = config_double(&sim.config, "ir.tolerance_pct", 10.0);
	ir.tolerance_us = config_double(&sim.config, "ir.tolerance_us", 60.0);
	ir.mark_gap = (uint64_t)config_int(&sim.config, "ir.mark_gap_us", 150) * per_us;
	ir.frame_gap = (uint64_t)config_int(&sim.config, "ir.frame_gap_us", 45000) * per_us;
	ir.repeat_window = (uint64_t)config_int(&sim.config, "ir.repeat_window_us", 150000) * per_us;
	ir.frames_per_shutter = (int)config_int(&sim.config, "ir.frames_per_shutter", FIRMWARE_IR_FRAMES);
	avr_irq_register_notify(ir.irq, on_ir, NULL);
	return 0;
}
