// The settings M500/M501/M502/M503 store, load, reset and report. The factory
// defaults come from the rig file through rig_defaults.h. EEPROM holds a header
// (magic, version, size), the settings and a CRC-16 over both.
#pragma once
#include <stdint.h>

#include "config.h"
#include "step_ratio.h"

struct AxisSettings {
    uint16_t full_steps_per_rev;
    uint16_t microsteps;
    uint16_t driven_teeth;
    uint16_t pinion_teeth;
    StepRatio ratio;            // the gear's ratio, or what M92 set
    int32_t max_speed_udeg_s;   // M203
    int32_t max_accel_udeg_s2;  // M201
    int32_t soft_min_udeg;      // M208 S1
    int32_t soft_max_udeg;      // M208
    int32_t home_udeg;          // M731: coordinate of the home switch
};

struct ShutterSettings {
    uint32_t carrier_hz;
    uint8_t frames;
    uint16_t gap_ms;
    uint8_t count;
    uint16_t durations_us[kShutterMaxEntries];  // marks at even index
};

struct Settings {
    AxisSettings axis[kAxes];
    uint8_t soft_limits;  // M211
    ShutterSettings shutter;
};

// Factory defaults: the rig file's values and the Nikon ML-L3 frame.
void default_settings(Settings* s);

// True if every value is in the range the firmware accepts (a loaded image is checked).
bool settings_valid(const Settings& s);

// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF), the checksum of the stored image.
uint16_t crc16_ccitt(const uint8_t* data, uint16_t size, uint16_t crc = 0xFFFF);

// EEPROM image: 'B' 'T' version size_lo size_hi, the Settings bytes, crc_lo crc_hi.
constexpr uint16_t kSettingsImageSize = 5 + sizeof(Settings) + 2;
void settings_to_image(const Settings& s, uint8_t* image);
// False (and *s untouched) if magic, version, size, CRC or a value is wrong.
bool settings_from_image(const uint8_t* image, Settings* s);
