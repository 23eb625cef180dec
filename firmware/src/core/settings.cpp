// Host-command code, not time-critical: loop optimisations cost flash here (docs/firmware-protocol.md).
#pragma GCC optimize("no-tree-loop-optimize")
#include "settings.h"

#include <string.h>

#include "rig_defaults.h"

void default_settings(Settings* s) {
    memset(s, 0, sizeof(*s));
    for (uint8_t i = 0; i < kAxes; ++i) {
        AxisSettings& a = s->axis[i];
        a.full_steps_per_rev = rig_defaults::kFullStepsPerRev[i];
        a.microsteps = rig_defaults::kMicrosteps[i];
        a.driven_teeth = rig_defaults::kDrivenTeeth[i];
        a.pinion_teeth = rig_defaults::kPinionTeeth[i];
        a.ratio = gear_ratio(a.full_steps_per_rev, a.microsteps, a.driven_teeth, a.pinion_teeth);
        a.max_speed_udeg_s = rig_defaults::kMaxSpeedUdegS[i];
        a.max_accel_udeg_s2 = rig_defaults::kMaxAccelUdegS2[i];
        a.soft_min_udeg = rig_defaults::kTravelMinUdeg[i];
        a.soft_max_udeg = rig_defaults::kTravelMaxUdeg[i];
        a.home_udeg = rig_defaults::kHomeUdeg[i];
    }
    s->soft_limits = 1;
    s->shutter.carrier_hz = kIrCarrierHz;
    s->shutter.frames = kIrFrames;
    s->shutter.gap_ms = kIrGapMs;
    // The Nikon ML-L3 frame, from facts.h.
    s->shutter.count = sizeof(kMlL3Us) / sizeof(kMlL3Us[0]);
    for (uint8_t i = 0; i < s->shutter.count; ++i) s->shutter.durations_us[i] = kMlL3Us[i];
}

bool settings_valid(const Settings& s) {
    for (const AxisSettings& a : s.axis) {
        if (a.full_steps_per_rev < kFullStepsPerRevMin || a.full_steps_per_rev > kFullStepsPerRevMax) return false;
        if (a.microsteps < kMicrostepsMin || a.microsteps > kMicrostepsMax) return false;
        if (a.driven_teeth < kGearTeethMin || a.driven_teeth > kGearTeethMax) return false;
        if (a.pinion_teeth < kGearTeethMin || a.pinion_teeth > kGearTeethMax) return false;
        if (!a.ratio.num || !a.ratio.den || a.ratio.den > 1000000) return false;
        if (a.max_speed_udeg_s <= 0 || a.max_accel_udeg_s2 <= 0) return false;
        if (a.soft_min_udeg >= a.soft_max_udeg) return false;
    }
    if (s.soft_limits > 1) return false;
    const ShutterSettings& t = s.shutter;
    if (t.carrier_hz < kCarrierHzMin || t.carrier_hz > kCarrierHzMax) return false;
    if (t.frames < kFramesMin || t.frames > kFramesMax || t.count < 1 || t.count > kShutterMaxEntries) return false;
    return true;
}

uint16_t crc16_ccitt(const uint8_t* data, uint16_t size, uint16_t crc) {
    while (size--) {
        crc ^= static_cast<uint16_t>(*data++) << 8;
        for (uint8_t bit = 0; bit < 8; ++bit)
            crc = (crc & 0x8000) ? static_cast<uint16_t>((crc << 1) ^ 0x1021)
                                 : static_cast<uint16_t>(crc << 1);
    }
    return crc;
}

void settings_to_image(const Settings& s, uint8_t* image) {
    image[0] = kEepromMagic[0];
    image[1] = kEepromMagic[1];
    image[2] = kSettingsVersion;
    image[3] = sizeof(Settings) & 0xFF;
    image[4] = sizeof(Settings) >> 8;
    memcpy(image + 5, &s, sizeof(Settings));
    const uint16_t crc = crc16_ccitt(image, 5 + sizeof(Settings));
    image[5 + sizeof(Settings)] = crc & 0xFF;
    image[6 + sizeof(Settings)] = crc >> 8;
}

bool settings_from_image(const uint8_t* image, Settings* s) {
    if (image[0] != kEepromMagic[0] || image[1] != kEepromMagic[1] || image[2] != kSettingsVersion) return false;
    if (image[3] != (sizeof(Settings) & 0xFF) || image[4] != (sizeof(Settings) >> 8)) return false;
    const uint16_t crc = crc16_ccitt(image, 5 + sizeof(Settings));
    if ((crc & 0xFF) != image[5 + sizeof(Settings)] || (crc >> 8) != image[6 + sizeof(Settings)])
        return false;
    Settings loaded;
    memcpy(&loaded, image + 5, sizeof(Settings));
    if (!settings_valid(loaded)) return false;
    *s = loaded;
    return true;
}
