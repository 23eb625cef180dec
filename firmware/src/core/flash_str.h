// Reply strings live in flash on the AVR (RAM is the scarce resource there) and in
// ordinary memory on the host. FS("text") makes one; print() takes it.
#pragma once
#include <stdint.h>

#ifdef __AVR__
#include <avr/pgmspace.h>
struct FlashStr { const char* p; };
// The string is a function-local static in flash (what PSTR does), wrapped at once.
#define FS(s) (__extension__({ static const char fs_text_[] PROGMEM = (s); FlashStr{&fs_text_[0]}; }))
inline char flash_char(const char* p) { return static_cast<char>(pgm_read_byte(p)); }
#define FLASH_TABLE PROGMEM
inline uint16_t flash_word(const uint16_t* p) { return pgm_read_word(p); }
#else
struct FlashStr { const char* p; };
#define FS(s) (FlashStr{s})
inline char flash_char(const char* p) { return *p; }
#define FLASH_TABLE
inline uint16_t flash_word(const uint16_t* p) { return *p; }
#endif
