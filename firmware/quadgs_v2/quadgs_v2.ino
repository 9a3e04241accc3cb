/*
 * quadgs v2: the flight program of the thesis quadrotor (appendix A.4) for an Arduino Mega
 * (ATmega1280 or ATmega2560), with the defects of the listing fixed and the protocol
 * extensions of PROTOCOL.md (boot disarmed, ARM, KILL, heartbeat failsafe, telemetry
 * profiles, the ground idle: armed with the stick down the ESCs get 1150 us). The estimator,
 * the controller and the protocol live in core/qg_core.c, plain C shared with the simulator's
 * twin; this file is the board around it:
 *
 *   sensors  IMU on analog pins 10, 11, 12 (accelerometer x, y, z) and 13, 14, 15 (gyro
 *            Z, Y, X), Sharp GP2D12 on analog pin 8, AREF = the IMU's 3.3 V (external);
 *            HMC6352 compass on I2C (pins 20, 21), read across two ticks (compass.h)
 *   ESCs     pins 6, 7, 8, 5 for M1..M4, hardware PWM at 50 Hz from timers 4 and 3 (esc_pwm.h)
 *   link     UART0 (pins 0, 1, the XBee shield) at QUADGS_BAUD, 115200 by default
 *   tick     every 20 ms from timer 3, ESC_TICK_LEAD_US before the ESC frame starts
 *   watchdog 120 ms: the ESC pulses are hardware PWM and would go on at the last width if
 *            the program hung; the reset instead leaves the pins floating (no pulses) and
 *            the sketch boots disarmed
 *
 * The plain avr-gcc build (firmware/Makefile) compiles this file as C++, so every function
 * is declared before use and no prototypes need generating.
 */
#include <Arduino.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <avr/wdt.h>

#include "compass.h"
#include "esc_pwm.h"
#include "qg_core.h"

#ifndef QUADGS_BAUD
#define QUADGS_BAUD 115200UL
#endif

/* analogRead channel of each entry of the core's adc[] = {ax, ay, az, gx, gy, gz, range}. */
static const uint8_t kAdcChannels[QG_ADC_CHANNELS] = {10, 11, 12, 15, 14, 13, 8};

static qg_state g_core;
static int16_t g_mag_tenths;
static uint16_t g_last_tick;
/* Ticks that came while the previous one was still running, and were skipped. */
static uint16_t g_missed_ticks;
static char g_line[QG_LINE_MAX];

static void read_adc(int16_t adc[QG_ADC_CHANNELS]);
static uint8_t receive_uplink(void);
static void control_tick(void);

void setup()
{
    /* After a watchdog reset the watchdog stays on at its shortest period: off until the
     * calibration is over (WDRF must be cleared first or WDE cannot be). */
    MCUSR = 0;
    wdt_disable();
    esc_begin();
    analogReference(EXTERNAL);
    Serial.begin(QUADGS_BAUD);
    compass_begin();
    qg_init(&g_core, QG_KIND_V2);

    Serial.println("Calculating offset. Please wait ");
    int16_t adc[QG_ADC_CHANNELS];
    for (int32_t i = 0; i < g_core.params.offset_readings; i++) {
        read_adc(adc);
        qg_calibrate_add(&g_core, adc, 0);
        delayMicroseconds(200);
    }
    qg_calibrate_finish(&g_core);
    g_last_tick = esc_ticks();
    wdt_enable(WDTO_120MS);
}

void loop()
{
    /* The tick interrupt only counts; the work runs here, where I2C (which needs
     * interrupts) and the serial ring are free to run. Between ticks the CPU idles: the
     * check and the sleep are atomic (sei takes effect after the next instruction), so a
     * tick cannot slip in between them and wait for the next wake-up. */
    cli();
    if (esc_ticks() == g_last_tick) {
        set_sleep_mode(SLEEP_MODE_IDLE);
        sleep_enable();
        sei();
        sleep_cpu();
        sleep_disable();
    }
    sei();
    const uint16_t tick = esc_ticks();
    if (tick != g_last_tick) {
        g_missed_ticks += (uint16_t)(tick - g_last_tick - 1u);
        g_last_tick = tick;
        control_tick();
    }
}

static void read_adc(int16_t adc[QG_ADC_CHANNELS])
{
    for (uint8_t i = 0; i < QG_ADC_CHANNELS; i++) {
        adc[i] = (int16_t)analogRead(kAdcChannels[i]);
    }
}

/* Move what UART0 received since the last tick into the core's ring. */
static uint8_t receive_uplink(void)
{
    uint8_t chunk[16];
    uint8_t total = 0;
    for (;;) {
        uint8_t n = 0;
        while (n < sizeof chunk && Serial.available() > 0) {
            chunk[n++] = (uint8_t)Serial.read();
        }
        if (n == 0) {
            return total;
        }
        qg_receive(&g_core, chunk, n);
        total = (uint8_t)(total + n);
    }
}

static void control_tick(void)
{
    wdt_reset();
    const uint32_t t_ms = millis();
    int16_t adc[QG_ADC_CHANNELS];
    read_adc(adc);
    compass_poll(&g_mag_tenths);
    receive_uplink();

    int16_t servo_us[4];
    float telemetry[QG_FULL_FIELD_COUNT];
    const int flags = qg_tick(&g_core, t_ms, adc, g_mag_tenths, servo_us, telemetry);
    for (uint8_t i = 0; i < ESC_COUNT; i++) {
        esc_write_us(i, servo_us[i] > 0 ? (uint16_t)servo_us[i] : 0u);
    }

    /* Telemetry last: the widths are already latched, and the 256-byte transmit ring takes
     * a whole full-profile line without waiting at 115200 baud. */
    const int n = qg_format_line(flags, telemetry, g_line, (int)sizeof g_line);
    if (n > 0) {
        Serial.write((const uint8_t *)g_line, (size_t)n);
    }
}
