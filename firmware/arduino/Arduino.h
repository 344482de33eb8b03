/*
 * An Arduino-compatible core for the cosim-uno board (a Cortex-M3 at 16 MHz with the
 * Uno's pin-out; see cosim/boards/cosim-uno.toml). Written for cosim; it follows the
 * Arduino language reference, not the AVR core's source.
 *
 * What differs from an AVR Uno, on purpose:
 *   - millis() and micros() are read from a microsecond counter (TIM0), exact to the
 *     cycle and without the AVR's 1.024 ms tick and its corrections.
 *   - delay() sleeps (WFI) and wakes on a compare alarm of a cycle counter (TIM1):
 *     delay(ms) lasts ms * 16000 cycles plus a constant. The core wakes only ~15 times a
 *     second besides, so an idle sketch costs the simulator little.
 *   - PWM pins (3, 5, 6, 9, 10, 11) drive the plant through their PWM channel for
 *     digitalWrite() as well as analogWrite(): wire PWM1.ch1, not GPIOA.9, for D9.
 *   - attachInterrupt() takes edges only (RISING, FALLING, CHANGE); LOW is not a level
 *     interrupt here. INPUT_PULLUP is accepted but the simulated pins have no pull-up.
 */
#ifndef ARDUINO_H
#define ARDUINO_H

#include <stdint.h>
#include <stddef.h>
#include <stdbool.h>
#include <math.h>

#define F_CPU 16000000UL
#define ARDUINO 10819

#define HIGH 0x1
#define LOW  0x0

#define INPUT        0x0
#define OUTPUT       0x1
#define INPUT_PULLUP 0x2

#define CHANGE  1
#define FALLING 2
#define RISING  3

#define LED_BUILTIN 13
#define NOT_AN_INTERRUPT (-1)

#define PI 3.1415926535897932384626433832795
#define HALF_PI 1.5707963267948966192313216916398
#define TWO_PI 6.283185307179586476925286766559
#define DEG_TO_RAD 0.017453292519943295769236907684886
#define RAD_TO_DEG 57.295779513082320876798154814105

#define DEC 10
#define HEX 16
#define OCT 8
#define BIN 2

typedef uint8_t byte;
typedef bool boolean;
typedef unsigned int word;

static const uint8_t A0 = 14;
static const uint8_t A1 = 15;
static const uint8_t A2 = 16;
static const uint8_t A3 = 17;
static const uint8_t A4 = 18;
static const uint8_t A5 = 19;
#define NUM_DIGITAL_PINS 20
#define NUM_ANALOG_INPUTS 6

/* Uno: external interrupt 0 is D2, 1 is D3. */
#define digitalPinToInterrupt(p) ((p) == 2 ? 0 : ((p) == 3 ? 1 : NOT_AN_INTERRUPT))

#define lowByte(w) ((uint8_t)((w) & 0xff))
#define highByte(w) ((uint8_t)((w) >> 8))
#define bitRead(value, bit) (((value) >> (bit)) & 0x01)
#define bitSet(value, bit) ((value) |= (1UL << (bit)))
#define bitClear(value, bit) ((value) &= ~(1UL << (bit)))
#define bitWrite(value, bit, bitvalue) ((bitvalue) ? bitSet(value, bit) : bitClear(value, bit))
#define bit(b) (1UL << (b))

#ifdef __cplusplus
template <typename T> static inline T constrain(T x, T lo, T hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}
/* min/max as templates, not macros, so std-style names elsewhere are not broken. */
template <typename T, typename U> static inline T min(T a, U b) { return a < (T)b ? a : (T)b; }
template <typename T, typename U> static inline T max(T a, U b) { return a > (T)b ? a : (T)b; }
static inline long map(long x, long in_min, long in_max, long out_min, long out_max)
{
    return (x - in_min) * (out_max - out_min) / (in_max - in_min) + out_min;
}
extern "C" {
#endif

void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t value);
int digitalRead(uint8_t pin);
int analogRead(uint8_t pin);
void analogWrite(uint8_t pin, int value);

unsigned long millis(void);
unsigned long micros(void);
void delay(unsigned long ms);
void delayMicroseconds(unsigned int us);

void attachInterrupt(uint8_t interrupt, void (*handler)(void), int mode);
void detachInterrupt(uint8_t interrupt);
void interrupts(void);
void noInterrupts(void);

/* The sketch's two functions; main() is the core's. */
void setup(void);
void loop(void);

/* Core internals shared between its files (not Arduino API). */
void arduino_init(void);
/* Sleep (WFI) until micros() reaches deadline_us (wrap-safe); returns at once if past. */
void arduino_sleep_until_us(unsigned long deadline_us);
/* Core cycles since the core started (TIM1, wraps every 2^32 cycles), and sleeping until
   they reach a value (wrap-safe within 2^31 cycles), exact to the cycle: false, at once,
   when the deadline has passed already. */
uint32_t arduino_cycles(void);
bool arduino_sleep_until_cycle(uint32_t deadline);

#ifdef __cplusplus
}
#include "HardwareSerial.h"
#endif

#endif
