/*
 * The four ESC outputs and the 50 Hz control tick, from the Mega's 16-bit timers 3 and 4.
 *
 * Both timers run in fast PWM mode 14 (TOP = ICRn = 39999) with prescaler 8 at 16 MHz:
 * one count is 0.5 us, one frame 20.000 ms (50 Hz), started together so that every ESC
 * pulse rises at the same instant. The compare outputs drive the ESC signal pins:
 *
 *   ESC 1 (M1 front) : OC4A = PH3 = Arduino pin 6   (the listing's servo1 pin)
 *   ESC 2 (M2 left)  : OC4B = PH4 = Arduino pin 7
 *   ESC 3 (M3 back)  : OC4C = PH5 = Arduino pin 8
 *   ESC 4 (M4 right) : OC3A = PE3 = Arduino pin 5
 *
 * Timer 3's second compare unit (OCR3B, pin 2 left disconnected) raises the control tick
 * ESC_TICK_LEAD_US before each frame starts: the tick samples the sensors, computes, and
 * writes the widths while the counter is past every pulse, so the double-buffered OCRs take
 * the new widths at the very next frame. Sample-to-pulse latency is ESC_TICK_LEAD_US.
 */
#ifndef QUADGS_ESC_PWM_H
#define QUADGS_ESC_PWM_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ESC_COUNT 4
/* Widths the ESC outputs accept [us]; 0 means no pulse at all (output held low). */
#define ESC_MAX_US 2200u
/* The tick comes this long before each frame's rising edge [us]. The tick's work up to
 * the ESC write must fit in it: 3.4 ms on average, 3.5 ms at most in simavr (firmware/
 * README.md); a later write still lands, one frame late, and is counted. */
#ifndef ESC_TICK_LEAD_US
#define ESC_TICK_LEAD_US 6000u
#endif

/* Configure timers 3 and 4, the four pins (low, no pulses) and the tick interrupt. */
void esc_begin(void);
/* Set one ESC's pulse width [us] from the next frame on; 0 stops its pulses (pin low). */
void esc_write_us(uint8_t esc, uint16_t width_us);
/* Number of ticks raised since esc_begin (wraps); read it with interrupts in mind. */
uint16_t esc_ticks(void);
/* Frames in which the ESC write came after the frame had started (one frame late). */
uint16_t esc_late_writes(void);

#ifdef __cplusplus
}
#endif

#endif
