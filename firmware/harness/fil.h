/*
 * Firmware in the loop: the compiled v2 sketch in simavr 1.6, as a shared library that
 * simulator/avr.py drives through ctypes, in lockstep with the Python plant.
 *
 * The harness plays every part the sketch talks to on the real board:
 *   ADC      16 analog inputs, set in counts of the 3.3 V AREF (read against AVCC they
 *            come out scaled, as on the board); simavr still times each conversion
 *   HMC6352  an I2C slave at 0x21: 'G' (RAM write) is accepted, 'A' latches the heading
 *            word set by fil_set_compass and answers a read 6 ms later (NACK before that)
 *   UART0    uplink bytes queued and fed at the line rate; downlink bytes collected
 *   ESCs     pulse widths measured between the edges of the timer pins 6, 7, 8, 5
 *            (PH3, PH4, PH5, PE3), in 0.5 us steps
 * No I/O, no threads: time advances only in fil_run_us.
 */
#ifndef QUADGS_FIL_H
#define QUADGS_FIL_H

#include <stdint.h>

#define FIL_ESC_COUNT 4
#define FIL_ADC_CHANNELS 16
/* fil_run_us results */
#define FIL_OK 0
#define FIL_CRASHED -1
#define FIL_DONE -2

typedef struct fil fil_t;

/* Load `elf_path` on a simulated `mcu` ("atmega1280" or "atmega2560") at 16 MHz. On failure
 * returns NULL with a one-line reason in err. */
fil_t *fil_new(const char *elf_path, const char *mcu, char *err, int err_size);
void fil_free(fil_t *f);

/* Analog input `channel` (0..15) reads `count` (0..1023) from now on. */
void fil_set_adc(fil_t *f, int channel, int count);
/* fil_set_adc for n channels at once: channels[i] reads counts[i]. */
void fil_set_adcs(fil_t *f, const int32_t *channels, const int64_t *counts, int n);
/* The heading word [tenths of degree] the compass latches at its next 'A' command; a
 * negative value makes the compass stop answering (absent part). */
void fil_set_compass(fil_t *f, int tenths);
/* Queue uplink bytes for UART0 (fed at the line rate); returns how many were queued. */
int fil_uart_send(fil_t *f, const uint8_t *data, int n);
/* Move up to `size` downlink bytes the sketch sent on UART0 into out; returns the count. */
int fil_uart_read(fil_t *f, uint8_t *out, int size);
/* Run the MCU for `us` microseconds of simulated time. */
int fil_run_us(fil_t *f, uint32_t us);
/* Simulated time since reset [us]. */
uint64_t fil_time_us(fil_t *f);
/* Last complete pulse width of each ESC output, in 0.5 us steps; 0 for an output that has
 * not pulsed for 25 ms (stopped). */
void fil_esc_halfus(fil_t *f, int32_t out[FIL_ESC_COUNT]);
/* Pulses completed on ESC output `esc` since the last call, oldest first (at most `size`;
 * the harness keeps the last FIL_PULSE_LOG): rise time [us since reset] and width [0.5 us
 * steps]. Returns the count. */
#define FIL_PULSE_LOG 256
int fil_esc_take_pulses(fil_t *f, int esc, uint64_t *rise_us, int32_t *halfus, int size);
/* Number of rising edges on each ESC output since reset. */
void fil_esc_pulses(fil_t *f, uint32_t out[FIL_ESC_COUNT]);
/* Copy `n` bytes of the MCU's data space (registers, I/O, SRAM) from `addr` into out;
 * returns the count copied (0 beyond the data space). */
int fil_peek(fil_t *f, uint32_t addr, uint8_t *out, int n);
/* CPU cycles since reset: out[0] all, out[1] spent asleep (SLEEP_MODE_IDLE). */
void fil_cycle_counts(fil_t *f, uint64_t out[2]);
/* Compass transactions: 'A' commands, reads answered, reads refused (busy or absent). */
void fil_compass_counts(fil_t *f, uint32_t out[3]);

#endif
