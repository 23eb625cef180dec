/* btfrig-simavr: runs the btfrig firmware ELF on a simulated ATmega2560 inside a model
 * of the rig (stepper drivers, end-stops, IR shutter LED, light MOSFET), with UART0 on a
 * pty. The first stdout line is "serial: PATH"; events follow as JSON lines.
 *
 * Usage: btfrig-simavr [--config FILE] [--set key=value]... [--events FILE]
 *                      [--realtime] [--max-seconds S] [--profile-vector N] FIRMWARE.elf
 * Control commands are read from stdin, one per line (EOF ends the run):
 *   reset | stall AXIS FRACTION | endstop LABEL open|closed|normal |
 *   uart corrupt RATE | uart drop RATE | realtime 0|1 | status | sync | quit
 */
#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "sim_avr.h"
#include "sim_elf.h"
#include "camera.h"
#include "drivers.h"
#include "irdecode.h"
#include "profile.h"
#include "serial_bridge.h"
#include "sim.h"

#include "avr_ioport.h"
#include "sim_io.h"

#define R_MCUSR 0x54
#define MCUSR_PORF 0x01
#define MCUSR_EXTRF 0x02

/* Instructions between two looks at the pty, stdin and the clock. */
#define BATCH 2000

sim_t sim;
static char control_line[256];
static size_t control_len;
static int control_enabled = 1;

static double wall_seconds(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void on_signal(int sig) { sim.quit = 1; }

/* simavr's default sleep hook sleeps on the wall clock; we keep our own pace. */
static void sleep_hook(avr_t *avr, avr_cycle_count_t how_long) {}

static void on_light(avr_irq_t *irq, uint32_t value, void *param)
{
	int on = (value ? 1 : 0) == sim.light_active_high;
	if (on == sim.light_on)
		return;
	sim.light_on = on;
	event_emit("light", "\"on\":%s", on ? "true" : "false");
}

/* After a DTR reset a Mega's bootloader waits before the firmware starts; hosts open the
 * port, configure it and flush their input meanwhile, so the banner is not lost. */
static double hold_until_wall;

void harness_board_reset(const char *cause)
{
	if (strcmp(cause, "dtr") == 0)
		hold_until_wall = wall_seconds() + config_double(&sim.config, "serial.boot_delay_s", 0.1);
	avr_reset(sim.avr);
	sim.avr->data[R_MCUSR] = strcmp(cause, "power-up") == 0 ? MCUSR_PORF : MCUSR_EXTRF;
	sim.halted = 0;
	drivers_refresh_switches();
	serial_bridge_after_reset();
	event_emit("reset", "\"cause\":\"%s\"", cause);
}

static void emit_summary(const char *kind)
{
	char isr[256], axes[1024];
	size_t used = 0;
	profile_format(isr, sizeof isr);
	for (int i = 0; i < AXIS_COUNT; i++) {
		axis_t *a = &sim.axes[i];
		used += snprintf(axes + used, sizeof axes - used,
				 "%s\"%c\":{\"seen\":%lld,\"dropped\":%lld,\"short_pulses\":%llu,\"min_interval_cycles\":%lld}",
				 i ? "," : "", a->name, (long long)a->steps_seen, (long long)a->steps_dropped,
				 (unsigned long long)a->short_pulses,
				 a->min_step_interval == UINT64_MAX ? -1LL : (long long)a->min_step_interval);
	}
	event_emit(kind, "\"shutters\":%llu,\"light\":%s,\"halted\":%s,%s,\"axes\":{%s}",
		   (unsigned long long)sim.shutters, sim.light_on ? "true" : "false",
		   sim.halted ? "true" : "false", isr, axes);
}

static int parse_stuck(const char *word)
{
	if (strcmp(word, "normal") == 0)
		return 0;
	if (strcmp(word, "open") == 0)
		return 1;
	if (strcmp(word, "closed") == 0)
		return 2;
	return -1;
}

static void run_control(char *line)
{
	char a[64] = "", b[64] = "", c[64] = "";
	int n = sscanf(line, "%63s %63s %63s", a, b, c);
	int ok = 1;
	if (n <= 0)
		return;
	if (strcmp(a, "reset") == 0) {
		harness_board_reset("external");
	} else if (strcmp(a, "quit") == 0) {
		sim.quit = 1;
	} else if (strcmp(a, "status") == 0) {
		emit_summary("status");
	} else if (strcmp(a, "sync") == 0 && n == 1) {
		/* nothing to do: the acknowledgement below follows every earlier event */
	} else if (strcmp(a, "realtime") == 0 && n == 2) {
		sim.realtime = atoi(b);
	} else if (strcmp(a, "stall") == 0 && n == 3 && strlen(b) == 1 && drivers_axis(b[0])) {
		drivers_set_stall(drivers_axis(b[0]), atof(c));
	} else if (strcmp(a, "endstop") == 0 && n == 3 && parse_stuck(c) >= 0) {
		ok = drivers_set_stuck(b, parse_stuck(c)) == 0;
	} else if (strcmp(a, "uart") == 0 && n == 3 && strcmp(b, "corrupt") == 0) {
		serial_bridge_set_fault("corrupt", atof(c));
	} else if (strcmp(a, "uart") == 0 && n == 3 && strcmp(b, "drop") == 0) {
		serial_bridge_set_fault("drop", atof(c));
	} else {
		ok = 0;
	}
	event_emit("control", "\"command\":\"%s%s%s%s%s\",\"ok\":%s", a, n > 1 ? " " : "", b, n > 2 ? " " : "", c,
		   ok ? "true" : "false");
}

static void poll_control(void)
{
	if (!control_enabled)
		return;
	char buf[256];
	ssize_t n = read(STDIN_FILENO, buf, sizeof buf);
	if (n == 0) {
		sim.quit = 1; /* our parent went away: end cleanly */
		return;
	}
	if (n < 0)
		return;
	for (ssize_t i = 0; i < n; i++) {
		if (buf[i] == '\n' || buf[i] == '\r') {
			control_line[control_len] = 0;
			run_control(control_line);
			control_len = 0;
		} else if (control_len < sizeof control_line - 1) {
			control_line[control_len++] = buf[i];
		}
	}
}

static void usage(void)
{
	fprintf(stderr, "usage: btfrig-simavr [--config FILE] [--set key=value]... [--events FILE] [--realtime]\n"
			"                     [--max-seconds S] [--profile-vector N] [--no-control] FIRMWARE.elf\n");
	exit(2);
}

int main(int argc, char **argv)
{
	const char *events_path = NULL, *firmware = NULL;
	double max_seconds = 0;
	int vector = -1;
	for (int i = 1; i < argc; i++) {
		if (strcmp(argv[i], "--config") == 0 && i + 1 < argc) {
			if (config_load(&sim.config, argv[++i]) < 0)
				return 2;
		} else if (strcmp(argv[i], "--set") == 0 && i + 1 < argc) {
			if (config_set(&sim.config, argv[++i]) < 0)
				return 2;
		} else if (strcmp(argv[i], "--events") == 0 && i + 1 < argc) {
			events_path = argv[++i];
		} else if (strcmp(argv[i], "--realtime") == 0) {
			sim.realtime = 1;
		} else if (strcmp(argv[i], "--max-seconds") == 0 && i + 1 < argc) {
			max_seconds = atof(argv[++i]);
		} else if (strcmp(argv[i], "--profile-vector") == 0 && i + 1 < argc) {
			vector = atoi(argv[++i]);
		} else if (strcmp(argv[i], "--no-control") == 0) {
			control_enabled = 0;
		} else if (argv[i][0] == '-' || firmware) {
			usage();
		} else {
			firmware = argv[i];
		}
	}
	if (!firmware)
		usage();

	/* stdout carries only our protocol (the serial line, then events); simavr's
	 * own chatter is sent to stderr. */
	int out_fd = dup(STDOUT_FILENO);
	dup2(STDERR_FILENO, STDOUT_FILENO);
	FILE *out = fdopen(out_fd, "w");
	sim.events = out;
	if (events_path) {
		sim.events = fopen(events_path, "w");
		if (!sim.events) {
			fprintf(stderr, "btfrig-simavr: --events %s: %s\n", events_path, strerror(errno));
			return 2;
		}
	}

	elf_firmware_t fw;
	memset(&fw, 0, sizeof fw);
	if (elf_read_firmware(firmware, &fw) != 0) {
		fprintf(stderr, "btfrig-simavr: %s: cannot read the firmware ELF\n", firmware);
		return 2;
	}
	const char *mcu = config_str(&sim.config, "mcu", "atmega2560");
	sim.avr = avr_make_mcu_by_name(mcu);
	if (!sim.avr) {
		fprintf(stderr, "btfrig-simavr: unknown MCU %s\n", mcu);
		return 2;
	}
	avr_init(sim.avr);
	fw.frequency = (uint32_t)config_int(&sim.config, "frequency", 16000000);
	avr_load_firmware(sim.avr, &fw);
	sim.avr->frequency = fw.frequency;
	sim.avr->sleep = sleep_hook;
	sim.avr->log = (int)config_int(&sim.config, "simavr.log", 1);

	if (drivers_init() < 0 || irdecode_init() < 0 || camera_init() < 0)
		return 2;
	char port;
	int bit;
	if (config_pin(&sim.config, "light.pin", &port, &bit) == 0) {
		sim.light_active_high = (int)config_int(&sim.config, "light.active_high", 1);
		sim.light_irq = avr_io_getirq(sim.avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit);
		avr_irq_register_notify(sim.light_irq, on_light, NULL);
	}
	if (vector >= 0)
		profile_init(vector);
	const char *path = serial_bridge_init();
	if (!path)
		return 2;
	fprintf(out, "serial: %s\n", path);
	fflush(out);

	signal(SIGINT, on_signal);
	signal(SIGTERM, on_signal);
	signal(SIGPIPE, SIG_IGN);
	if (control_enabled)
		fcntl(STDIN_FILENO, F_SETFL, fcntl(STDIN_FILENO, F_GETFL) | O_NONBLOCK);

	harness_board_reset("power-up");
	double wall_start = wall_seconds();
	double sim_start = sim_seconds();
	while (!sim.quit) {
		if (hold_until_wall > 0) {
			if (wall_seconds() < hold_until_wall) {
				serial_bridge_poll();
				poll_control();
				usleep(1000);
				continue;
			}
			hold_until_wall = 0;
		}
		for (int i = 0; i < BATCH; i++) {
			int state = avr_run(sim.avr);
			if (profile.vector >= 0)
				profile_step();
			if (state == cpu_Done || state == cpu_Crashed) {
				if (!sim.halted)
					event_emit(state == cpu_Done ? "halted" : "crashed", "\"pc\":%u", sim.avr->pc);
				sim.halted = 1;
				break;
			}
		}
		serial_bridge_poll();
		drivers_poll_idle();
		camera_poll();
		poll_control();
		if (sim.halted)
			usleep(1000); /* nothing runs until a reset: do not spin */
		if (max_seconds > 0 && sim_seconds() >= max_seconds)
			break;
		if (sim.realtime) {
			double ahead = (sim_seconds() - sim_start) - (wall_seconds() - wall_start);
			if (ahead > 0.002)
				usleep((useconds_t)(ahead * 1e6));
		}
	}
	emit_summary("exit");
	fclose(sim.events);
	if (sim.events != out)
		fclose(out);
	return 0;
}
