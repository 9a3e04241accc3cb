/* The ESC outputs and the control tick on timers 3 and 4: see esc_pwm.h. */
#include "esc_pwm.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

/* 0.5 us per count: 16 MHz / 8. */
#define COUNTS_PER_US 2u
#define FRAME_TOP 39999u
#define TICK_COUNT (FRAME_TOP - COUNTS_PER_US * ESC_TICK_LEAD_US)

static volatile uint16_t g_ticks;
static uint16_t g_late_writes;

ISR(TIMER3_COMPB_vect) { g_ticks++; }

void esc_begin(void)
{
    /* Pins low and outputs before any compare unit is connected to them. */
    PORTH &= (uint8_t)~(_BV(PH3) | _BV(PH4) | _BV(PH5));
    DDRH |= _BV(PH3) | _BV(PH4) | _BV(PH5);
    PORTE &= (uint8_t)~_BV(PE3);
    DDRE |= _BV(PE3);

    /* Halt the prescaler so that both timers start on the same clock edge; TOP and the
     * compare values go in before the clock select, which starts the count. */
    GTCCR = _BV(TSM) | _BV(PSRSYNC);
    TCCR3A = _BV(WGM31);
    TCCR4A = _BV(WGM41);
    ICR3 = FRAME_TOP;
    ICR4 = FRAME_TOP;
    OCR3A = 0;
    OCR4A = 0;
    OCR4B = 0;
    OCR4C = 0;
    OCR3B = TICK_COUNT;
    TCNT3 = 0;
    TCNT4 = 0;
    TIFR3 = _BV(OCF3B);
    TIMSK3 = _BV(OCIE3B);
    TIMSK4 = 0;
    TCCR3B = _BV(WGM33) | _BV(WGM32) | _BV(CS31);
    TCCR4B = _BV(WGM43) | _BV(WGM42) | _BV(CS41);
    GTCCR = 0;
}

void esc_write_us(uint8_t esc, uint16_t width_us)
{
    if (width_us > ESC_MAX_US) {
        width_us = ESC_MAX_US;
    }
    /* Fast PWM holds the pin high for OCR + 1 counts. */
    const uint16_t ocr = width_us ? (uint16_t)(COUNTS_PER_US * width_us - 1u) : 0u;
    uint16_t tcnt;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        tcnt = TCNT3;
        switch (esc) {
        case 0:
            OCR4A = ocr;
            if (width_us) {
                TCCR4A |= _BV(COM4A1);
            } else {
                TCCR4A &= (uint8_t)~_BV(COM4A1);
                PORTH &= (uint8_t)~_BV(PH3);
            }
            break;
        case 1:
            OCR4B = ocr;
            if (width_us) {
                TCCR4A |= _BV(COM4B1);
            } else {
                TCCR4A &= (uint8_t)~_BV(COM4B1);
                PORTH &= (uint8_t)~_BV(PH4);
            }
            break;
        case 2:
            OCR4C = ocr;
            if (width_us) {
                TCCR4A |= _BV(COM4C1);
            } else {
                TCCR4A &= (uint8_t)~_BV(COM4C1);
                PORTH &= (uint8_t)~_BV(PH5);
            }
            break;
        case 3:
            OCR3A = ocr;
            if (width_us) {
                TCCR3A |= _BV(COM3A1);
            } else {
                TCCR3A &= (uint8_t)~_BV(COM3A1);
                PORTE &= (uint8_t)~_BV(PE3);
            }
            break;
        default:
            break;
        }
    }
    /* A tick's writes belong between its interrupt and TOP; a counter below the tick's
     * count means the frame they were meant for has begun: they take effect one frame
     * late. */
    if (tcnt < TICK_COUNT) {
        g_late_writes++;
    }
}

uint16_t esc_ticks(void)
{
    uint16_t ticks;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { ticks = g_ticks; }
    return ticks;
}

uint16_t esc_late_writes(void) { return g_late_writes; }
