// Fixed sizes and rates of the firmware (the rig's own numbers are settings). Those the
// simavr harness, the twin or the host also need come from facts.h, generated from
// firmware/facts.yaml (axes, planner size, step tick, minimum step rate, busy cadence,
// default feed, homing, the ML-L3 frame, the settings ranges); the rest are the
// firmware's own.
#pragma once
#include <stdint.h>

#include "facts.h"

constexpr uint8_t kCommandQueue = 4;       // commands read ahead (Marlin's BUFSIZE)
constexpr uint32_t kStepTimerHz = 2000000; // Timer1's clock: 16 MHz / 8
constexpr uint32_t kStepTickMinHz = 4000;  // its lowest rate, for slow moves
constexpr uint8_t kTicksPerStep = 8;       // tick rate = 8 x the block's nominal step rate
// The step interrupt's cost in CPU cycles, measured under simavr (docs/benchmarks.md,
// section simavr: 212 cycles for a tick without a step, 637 for one stepping all four
// axes), rounded up. The planner keeps ticks x kTickCycles + steps x step cost below
// kStepCpuBudget cycles per second, so a move takes the time it was planned to take and
// the main loop keeps the rest of the CPU.
constexpr float kTickCycles = 220.0f;
constexpr float kStepEventCycles = 100.0f;  // a step event's fixed part ...
constexpr float kAxisStepCycles = 100.0f;   // ... and its part per moving axis
constexpr float kStepCpuBudget = 0.8f * 16000000.0f;
constexpr float kSlowestStepRate = 1.0f;   // steps/s: no move is slower than this
