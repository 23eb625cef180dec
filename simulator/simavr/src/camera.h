/* The camera body's timing: the exposure window after each decoded IR trigger, the RAW
 * buffer and the card writes, in simulated time (docs/simulator.md, "The camera body").
 * The Python twin has the same model (btfrig_sim/camera/body.py). */
#ifndef BTFRIG_CAMERA_H
#define BTFRIG_CAMERA_H

int camera_init(void);
/* The IR decoder recognised a shutter frame now: the camera exposes, or refuses. */
void camera_trigger(void);
/* Emits the exposure samples and card writes whose time has come. */
void camera_poll(void);

#endif
