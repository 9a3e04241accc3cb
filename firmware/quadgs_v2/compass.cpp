/* The HMC6352 read split across two ticks: see compass.h. */
#include "compass.h"

#include <Arduino.h>
#include <Wire.h>

/* HMC6352 commands and its RAM map (data sheet). */
#define CMD_WRITE_RAM 'G'
#define CMD_GET_DATA 'A'
#define RAM_OUTPUT_MODE 0x4E
#define OUTPUT_MODE_HEADING 0x00
#define HEADING_TENTHS_MAX 3599
/* A stuck bus must not stop the control loop: give up after this long [us]. */
#define BUS_TIMEOUT_US 2000u

static uint16_t g_failures;

static void request_reading(void)
{
    Wire.beginTransmission(COMPASS_I2C_ADDRESS);
    Wire.write((uint8_t)CMD_GET_DATA);
    Wire.endTransmission();
}

void compass_begin(void)
{
    Wire.begin();
    Wire.setWireTimeout(BUS_TIMEOUT_US, true);
    Wire.beginTransmission(COMPASS_I2C_ADDRESS);
    Wire.write((uint8_t)CMD_WRITE_RAM);
    Wire.write((uint8_t)RAM_OUTPUT_MODE);
    Wire.write((uint8_t)OUTPUT_MODE_HEADING);
    Wire.endTransmission();
    /* The RAM write needs 70 us before the next command. */
    delayMicroseconds(100);
    request_reading();
}

uint8_t compass_poll(int16_t *reading_tenths)
{
    uint8_t fresh = 0;
    if (Wire.requestFrom((uint8_t)COMPASS_I2C_ADDRESS, (uint8_t)2) == 2) {
        const uint8_t msb = (uint8_t)Wire.read();
        const uint8_t lsb = (uint8_t)Wire.read();
        const uint16_t word = (uint16_t)((msb << 8) | lsb);
        if (word <= HEADING_TENTHS_MAX) {
            *reading_tenths = (int16_t)word;
            fresh = 1;
        }
    }
    while (Wire.available()) {
        Wire.read();
    }
    if (!fresh) {
        g_failures++;
    }
    request_reading();
    return fresh;
}

uint16_t compass_failures(void) { return g_failures; }
