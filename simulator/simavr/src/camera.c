#include "camera.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sim.h"

#define CAMERA_MAX_BUFFER 256

static struct {
	double exposure_s, write_s;
	int buffer_frames, samples;
	uint64_t frames;                      /* frames exposed since power-up */
	/* the exposure under way */
	int exposing;
	double start, end, write_done;
	int next_sample;
	int64_t seen_at_start[AXIS_COUNT];
	/* frames in the buffer (exposing or waiting for the card), oldest first */
	double written_at[CAMERA_MAX_BUFFER];
	uint64_t frame_of[CAMERA_MAX_BUFFER];
	int held;
	double card_free;                     /* when the card finishes its last write */
} cam;

int camera_init(void)
{
	memset(&cam, 0, sizeof cam);
	cam.exposure_s = config_double(&sim.config, "camera.exposure_s", 0.5);
	cam.write_s = config_double(&sim.config, "camera.write_s", 0.0);
	cam.buffer_frames = (int)config_int(&sim.config, "camera.buffer_frames", 15);
	cam.samples = (int)config_int(&sim.config, "camera.samples", 9);
	if (!(cam.exposure_s >= 0) || !(cam.write_s >= 0) || cam.buffer_frames < 1 ||
	    cam.buffer_frames > CAMERA_MAX_BUFFER || cam.samples < 2) {
		fprintf(stderr, "btfrig-simavr: camera settings: need exposure_s >= 0, write_s >= 0, "
				"1 <= buffer_frames <= %d, samples >= 2\n", CAMERA_MAX_BUFFER);
		return -1;
	}
	return 0;
}

static double sample_time(int k)
{
	return cam.start + (cam.end - cam.start) * k / (cam.samples - 1);
}

static void release_written(double now)
{
	while (cam.held && cam.written_at[0] <= now) {
		event_emit("frame_written", "\"frame\":%llu", (unsigned long long)cam.frame_of[0]);
		memmove(cam.written_at, cam.written_at + 1, (cam.held - 1) * sizeof cam.written_at[0]);
		memmove(cam.frame_of, cam.frame_of + 1, (cam.held - 1) * sizeof cam.frame_of[0]);
		cam.held--;
	}
}

void camera_trigger(void)
{
	double now = sim_seconds();
	camera_poll();
	if (cam.exposing) {
		event_emit("camera_busy", "\"frame\":%llu", (unsigned long long)cam.frames);
		return;
	}
	if (cam.held >= cam.buffer_frames) {
		event_emit("camera_buffer_full", "\"buffered\":%d,\"capacity\":%d", cam.held, cam.buffer_frames);
		return;
	}
	cam.frames++;
	cam.exposing = 1;
	cam.start = now;
	cam.end = now + cam.exposure_s;
	cam.write_done = fmax(cam.end, cam.card_free) + cam.write_s;
	cam.card_free = cam.write_done;
	cam.written_at[cam.held] = cam.write_done;
	cam.frame_of[cam.held] = cam.frames;
	cam.held++;
	for (int i = 0; i < AXIS_COUNT; i++)
		cam.seen_at_start[i] = sim.axes[i].steps_seen;
	cam.next_sample = 0;
	camera_poll(); /* sample 0 is now */
}

void camera_poll(void)
{
	double now = sim_seconds();
	while (cam.exposing && sample_time(cam.next_sample) <= now) {
		int k = cam.next_sample++;
		if (k < cam.samples - 1) {
			event_emit("exposure", "\"frame\":%llu,\"k\":%d,\"of\":%d", (unsigned long long)cam.frames, k,
				   cam.samples);
			continue;
		}
		char during[256];
		size_t used = 0;
		for (int i = 0; i < AXIS_COUNT; i++)
			used += snprintf(during + used, sizeof during - used, "%s\"%c\":%lld", i ? "," : "",
					 sim.axes[i].name, (long long)(sim.axes[i].steps_seen - cam.seen_at_start[i]));
		event_emit("exposure", "\"frame\":%llu,\"k\":%d,\"of\":%d,\"steps_during\":{%s},\"write_done_t\":%.7f",
			   (unsigned long long)cam.frames, k, cam.samples, during, cam.write_done);
		cam.exposing = 0;
	}
	release_written(now);
}
