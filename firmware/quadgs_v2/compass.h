/*
 * The HMC6352 compass on I2C (Arduino Mega pins 20 = SDA, 21 = SCL), without waiting.
 *
 * The listing sent the 'A' (get data) command and then waited 10 ms inside the control tick
 * for the answer. Here the tick collects the answer of the 'A' command sent at the previous
 * tick (20 ms earlier, well past the 6 ms the part needs) and then sends the next 'A'. The
 * heading the estimator sees was measured about one tick (18-20 ms) before the IMU sample
 * it is fused with; each bus transaction takes about 0.3 ms at 100 kHz.
 */
#ifndef QUADGS_COMPASS_H
#define QUADGS_COMPASS_H

#include <stdint.h>

/* 7-bit I2C address of the HMC6352 (the data sheet's 0x42 write address, shifted). */
#define COMPASS_I2C_ADDRESS 0x21

/* Start the bus, select heading output mode and request the first reading. */
void compass_begin(void);
/* Collect the reading requested at the previous call (tenths of degree, 0..3599) into
 * *reading_tenths and request the next one. Returns 1 on a fresh valid reading; 0 leaves
 * *reading_tenths unchanged (bus error, no answer or an out-of-range word). */
uint8_t compass_poll(int16_t *reading_tenths);
/* Polls that returned no fresh reading since boot. */
uint16_t compass_failures(void);

#endif
