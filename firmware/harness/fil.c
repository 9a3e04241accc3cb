/* Firmware in the loop on simavr 1.6: see fil.h. */
#include "fil.h"

#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <avr_adc.h>
#include <avr_extint.h>
#include <avr_ioport.h>
#include <avr_timer.h>
#include <avr_twi.h>
#include <avr_uart.h>
#include <sim_avr.h>
#include <sim_elf.h>
#include <sim_irq.h>

#define CPU_HZ 16000000u
#define CYCLES_PER_US (CPU_HZ / 1000000u)
#define ADC_FULL_SCALE 1023u
/* The ATmega1280/2560 ADC registers (data-space addresses) and bits. */
#define REG_ADCL 0x78
#define REG_ADCH 0x79
#define REG_ADCSRB 0x7B
#define REG_ADMUX 0x7C
#define BIT_MUX5 3
#define BIT_ADLAR 5
/* The counts are the IMU's against AREF = 3.3 V; a sketch that forgot
 * analogReference(EXTERNAL) measures against AVCC = 5 V and reads them scaled down. */
#define AREF_MV 3300u
#define AVCC_MV 5000u
/* One 0.5 us step of the ESC timers is 8 CPU cycles. */
#define CYCLES_PER_HALF_US (CYCLES_PER_US / 2u)
/* An output without a rising edge for longer than a frame and a bit is stopped. */
#define ESC_STALE_CYCLES (25000u * CYCLES_PER_US)
/* HMC6352: 8-bit bus addresses of the 7-bit address 0x21, and its get-data time. */
#define COMPASS_WRITE_ADDR 0x42
#define COMPASS_READ_ADDR 0x43
#define COMPASS_CONVERSION_CYCLES (6000u * CYCLES_PER_US)
#define UPLINK_QUEUE 4096
#define DOWNLINK_QUEUE 65536

typedef struct {
    fil_t *owner;
    avr_cycle_count_t rise_cycle;
    int high;
    uint32_t width_cycles;
    uint32_t pulses;
    /* completed pulses not yet taken: rise cycle and width */
    avr_cycle_count_t log_rise[FIL_PULSE_LOG];
    uint32_t log_width[FIL_PULSE_LOG];
    int log_head, log_count;
} esc_pin_t;

struct fil {
    avr_t *avr;
    int adc_count[FIL_ADC_CHANNELS];
    avr_adc_t *adc; /* simavr's ADC, whose conversion timing we keep */
    avr_irq_t *uart_in;
    avr_irq_t *compass_irq; /* [0] our answers into the TWI, [1] the TWI's messages to us */
    esc_pin_t esc[FIL_ESC_COUNT];

    /* UART0: uplink bytes wait here until simavr's receive FIFO has room. */
    uint8_t up[UPLINK_QUEUE];
    int up_head, up_count;
    int uart_full;
    uint8_t down[DOWNLINK_QUEUE];
    int down_head, down_count;

    /* HMC6352 */
    int compass_heading;   /* word the next 'A' latches; < 0: the part is absent */
    int compass_selected;  /* 0, or the address byte of the transaction addressed to us */
    int compass_index;     /* bytes of the current transaction */
    uint16_t compass_word; /* latched by the last 'A' */
    avr_cycle_count_t compass_ready_cycle;
    int compass_has_data;
    uint32_t compass_counts[3];

    int run_done;
    avr_cycle_count_t run_target; /* absolute, so that overshoots do not accumulate */
    avr_cycle_count_t sleep_cycles;
};

/* ADCL read: the conversion result of the selected single-ended channel. */
static uint8_t read_adcl(struct avr_t *avr, avr_io_addr_t addr, void *param)
{
    (void)addr;
    fil_t *f = param;
    const uint8_t admux = avr->data[REG_ADMUX];
    const int mux = (admux & 0x1f) | ((avr->data[REG_ADCSRB] >> BIT_MUX5) & 1) << 5;
    uint32_t reg = 0;
    if (mux < 8) {
        reg = (uint32_t)f->adc_count[mux];
    } else if (mux >= 32 && mux < 40) {
        reg = (uint32_t)f->adc_count[mux - 24];
    }
    const uint8_t refs = admux >> 6;
    if (refs == 1) {
        reg = reg * AREF_MV / AVCC_MV;
    } else if (refs != 0) {
        /* Internal 1.1 V or 2.56 V reference: the 3.3 V signals are over range. */
        reg = reg * AREF_MV / (refs == 2 ? 1100u : 2560u);
        reg = reg > ADC_FULL_SCALE ? ADC_FULL_SCALE : reg;
    }
    if (admux & (1 << BIT_ADLAR)) {
        reg <<= 6;
    }
    avr->data[REG_ADCL] = (uint8_t)reg;
    avr->data[REG_ADCH] = (uint8_t)(reg >> 8);
    f->adc->read_status = 1;
    return avr->data[REG_ADCL];
}

/* simavr 1.6 maps WGM mode 14 of the 16-bit timers (fast PWM, TOP = ICRn) to its phase
 * correct kind, whose OCR writes never reach the compare units: correct the table before
 * the sketch configures the timers. */
static void fix_fast_pwm_icr(avr_t *avr)
{
    for (avr_io_t *io = avr->io_port; io; io = io->next) {
        if (!io->kind || strcmp(io->kind, "timer") != 0) {
            continue;
        }
        avr_timer_t *timer = (avr_timer_t *)io;
        avr_timer_wgm_t *mode = &timer->wgm_op[14];
        if (mode->kind == avr_timer_wgm_pwm && mode->top == avr_timer_wgm_reg_icr) {
            mode->kind = avr_timer_wgm_fast_pwm;
            mode->size = 16;
        }
    }
}

static void set_err(char *err, int size, const char *what, const char *detail)
{
    if (err && size > 0) {
        snprintf(err, (size_t)size, "%s: %s", what, detail);
    }
}

static void feed_uart(fil_t *f)
{
    while (f->up_count > 0 && !f->uart_full) {
        const uint8_t byte = f->up[f->up_head];
        f->up_head = (f->up_head + 1) % UPLINK_QUEUE;
        f->up_count--;
        avr_raise_irq(f->uart_in, byte);
    }
}

static void on_uart_xon(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)value;
    fil_t *f = param;
    f->uart_full = 0;
    feed_uart(f);
}

static void on_uart_xoff(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    fil_t *f = param;
    f->uart_full = value != 0;
}

static void on_uart_output(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    fil_t *f = param;
    if (f->down_count == DOWNLINK_QUEUE) {
        /* The reader fell 64 KiB behind: drop the oldest byte rather than stall the MCU. */
        f->down_head = (f->down_head + 1) % DOWNLINK_QUEUE;
        f->down_count--;
    }
    f->down[(f->down_head + f->down_count) % DOWNLINK_QUEUE] = (uint8_t)value;
    f->down_count++;
}

static void on_esc_pin(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    esc_pin_t *pin = param;
    const avr_cycle_count_t now = pin->owner->avr->cycle;
    const int high = value != 0;
    if (high == pin->high) {
        return;
    }
    pin->high = high;
    if (high) {
        pin->rise_cycle = now;
        pin->pulses++;
    } else if (pin->pulses > 0) {
        pin->width_cycles = (uint32_t)(now - pin->rise_cycle);
        if (pin->log_count == FIL_PULSE_LOG) {
            pin->log_head = (pin->log_head + 1) % FIL_PULSE_LOG;
            pin->log_count--;
        }
        const int at = (pin->log_head + pin->log_count) % FIL_PULSE_LOG;
        pin->log_rise[at] = pin->rise_cycle;
        pin->log_width[at] = pin->width_cycles;
        pin->log_count++;
    }
}

static int32_t to_halfus(uint32_t width_cycles)
{
    return (int32_t)((width_cycles + CYCLES_PER_HALF_US / 2u) / CYCLES_PER_HALF_US);
}

static void compass_reply(fil_t *f, uint8_t msg, uint8_t data)
{
    avr_raise_irq(f->compass_irq + TWI_IRQ_INPUT,
                  avr_twi_irq_msg(msg, (uint8_t)f->compass_selected, data));
}

/* The HMC6352's side of each bus event the TWI master raises. */
static void on_twi_message(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    fil_t *f = param;
    avr_twi_msg_irq_t m;
    m.u.v = value;
    const avr_cycle_count_t now = f->avr->cycle;

    if (m.u.twi.msg & TWI_COND_STOP) {
        f->compass_selected = 0;
        f->compass_index = 0;
    }
    if (m.u.twi.msg & TWI_COND_START) {
        f->compass_selected = 0;
        f->compass_index = 0;
        const uint8_t addr = m.u.twi.addr;
        if (f->compass_heading < 0) {
            return;
        }
        if (addr == COMPASS_WRITE_ADDR) {
            f->compass_selected = addr;
            compass_reply(f, TWI_COND_ACK, 1);
        } else if (addr == COMPASS_READ_ADDR) {
            /* Busy converting, or nothing requested: the part does not answer. */
            if (f->compass_has_data && now >= f->compass_ready_cycle) {
                f->compass_selected = addr;
                f->compass_counts[1]++;
                compass_reply(f, TWI_COND_ACK, 1);
            } else {
                f->compass_counts[2]++;
            }
        }
        return;
    }
    if (!f->compass_selected) {
        return;
    }
    if (m.u.twi.msg & TWI_COND_WRITE) {
        compass_reply(f, TWI_COND_ACK, 1);
        if (f->compass_index == 0 && m.u.twi.data == 'A') {
            f->compass_word = (uint16_t)f->compass_heading;
            f->compass_ready_cycle = now + COMPASS_CONVERSION_CYCLES;
            f->compass_has_data = 1;
            f->compass_counts[0]++;
        }
        f->compass_index++;
    }
    if (m.u.twi.msg & TWI_COND_READ) {
        const uint8_t byte = f->compass_index == 0   ? (uint8_t)(f->compass_word >> 8)
                             : f->compass_index == 1 ? (uint8_t)(f->compass_word & 0xff)
                                                     : 0;
        compass_reply(f, TWI_COND_READ, byte);
        f->compass_index++;
    }
}

fil_t *fil_new(const char *elf_path, const char *mcu, char *err, int err_size)
{
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    /* simavr 1.6 reports every loaded section on stdout: keep the host's stdout clean. */
    fflush(stdout);
    const int saved_stdout = dup(STDOUT_FILENO);
    const int devnull = open("/dev/null", O_WRONLY);
    if (saved_stdout >= 0 && devnull >= 0) {
        dup2(devnull, STDOUT_FILENO);
    }
    const int read_failed = elf_read_firmware(elf_path, &fw) != 0;
    avr_t *avr = read_failed ? NULL : avr_make_mcu_by_name(mcu);
    if (avr) {
        avr_init(avr);
        avr->log = LOG_ERROR;
        avr_load_firmware(avr, &fw);
    }
    /* avr_load_firmware copied what it needs. */
    free(fw.flash);
    free(fw.eeprom);
    free(fw.fuse);
    free(fw.lockbits);
    fflush(stdout);
    if (saved_stdout >= 0 && devnull >= 0) {
        dup2(saved_stdout, STDOUT_FILENO);
    }
    if (saved_stdout >= 0) {
        close(saved_stdout);
    }
    if (devnull >= 0) {
        close(devnull);
    }
    if (read_failed) {
        set_err(err, err_size, elf_path, "cannot read the ELF file");
        return NULL;
    }
    if (!avr) {
        set_err(err, err_size, mcu, "simavr knows no such MCU");
        return NULL;
    }
    fil_t *f = calloc(1, sizeof *f);
    if (!f) {
        set_err(err, err_size, "fil_new", "out of memory");
        return NULL;
    }
    f->avr = avr;
    avr->frequency = CPU_HZ;
    avr->aref = AREF_MV;
    avr->vcc = 5000;
    avr->avcc = 5000;
    fix_fast_pwm_icr(avr);
    /* Without this simavr 1.6 polls the external-interrupt pins on every cycle. */
    for (uint8_t i = 0; i < 8; i++) {
        avr_extint_set_strict_lvl_trig(avr, i, 0);
    }

    /* simavr 1.6 keeps only ADC0..7 (adc_values[8]) and reads channels 8..15 out of bounds:
     * the result register is computed here instead, at the same moment (the read of ADCL),
     * while simavr's ADC still times the conversion. */
    avr_io_addr_t adcl_io = AVR_DATA_TO_IO(REG_ADCL);
    f->adc = avr->io[adcl_io].r.param;
    avr->io[adcl_io].r.c = read_adcl;
    avr->io[adcl_io].r.param = f;

    /* No echo of the sketch's output on the console, no real-time waits while it polls. */
    uint32_t uart_flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &uart_flags);
    f->uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_uart_output, f);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            on_uart_xon, f);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            on_uart_xoff, f);

    static const char *compass_irq_names[2] = {"8>hmc6352.out", "32<hmc6352.in"};
    f->compass_irq = avr_alloc_irq(&avr->irq_pool, 0, 2, compass_irq_names);
    avr_irq_register_notify(f->compass_irq + TWI_IRQ_OUTPUT, on_twi_message, f);
    avr_connect_irq(f->compass_irq + TWI_IRQ_INPUT,
                    avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT));
    avr_connect_irq(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT),
                    f->compass_irq + TWI_IRQ_OUTPUT);

    static const char esc_port[FIL_ESC_COUNT] = {'H', 'H', 'H', 'E'};
    static const int esc_bit[FIL_ESC_COUNT] = {3, 4, 5, 3};
    for (int i = 0; i < FIL_ESC_COUNT; i++) {
        f->esc[i].owner = f;
        avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(esc_port[i]),
                                              esc_bit[i]),
                                on_esc_pin, &f->esc[i]);
    }
    for (int ch = 0; ch < FIL_ADC_CHANNELS; ch++) {
        fil_set_adc(f, ch, 0);
    }
    return f;
}

void fil_free(fil_t *f)
{
    if (!f) {
        return;
    }
    /* avr_terminate frees the flash, the data space and the peripherals; the avr_t itself
     * is the malloc'd copy avr_make_mcu_by_name made of the core's template. */
    avr_terminate(f->avr);
    free(f->avr);
    free(f);
}

void fil_set_adc(fil_t *f, int channel, int count)
{
    if (channel < 0 || channel >= FIL_ADC_CHANNELS) {
        return;
    }
    f->adc_count[channel] = count < 0 ? 0 : count > (int)ADC_FULL_SCALE ? (int)ADC_FULL_SCALE : count;
}

void fil_set_adcs(fil_t *f, const int32_t *channels, const int64_t *counts, int n)
{
    for (int i = 0; i < n; i++) {
        const int64_t c = counts[i];
        fil_set_adc(f, channels[i], c < 0 ? 0 : c > (int64_t)ADC_FULL_SCALE ? (int)ADC_FULL_SCALE : (int)c);
    }
}

void fil_set_compass(fil_t *f, int tenths) { f->compass_heading = tenths; }

int fil_uart_send(fil_t *f, const uint8_t *data, int n)
{
    int queued = 0;
    while (queued < n && f->up_count < UPLINK_QUEUE) {
        f->up[(f->up_head + f->up_count) % UPLINK_QUEUE] = data[queued];
        f->up_count++;
        queued++;
    }
    feed_uart(f);
    return queued;
}

int fil_uart_read(fil_t *f, uint8_t *out, int size)
{
    int n = 0;
    while (n < size && f->down_count > 0) {
        out[n++] = f->down[f->down_head];
        f->down_head = (f->down_head + 1) % DOWNLINK_QUEUE;
        f->down_count--;
    }
    return n;
}

static avr_cycle_count_t on_run_deadline(struct avr_t *avr, avr_cycle_count_t when, void *param)
{
    (void)avr;
    (void)when;
    ((fil_t *)param)->run_done = 1;
    return 0;
}

/* simavr's default sleep callback waits in real time; the loop runs as fast as it can. */
static void sleep_not(avr_t *avr, avr_cycle_count_t how_long)
{
    (void)avr;
    (void)how_long;
}

int fil_run_us(fil_t *f, uint32_t us)
{
    avr_t *avr = f->avr;
    avr->sleep = sleep_not;
    f->run_done = 0;
    /* A cycle timer at the deadline also bounds how far a sleeping CPU jumps ahead. The
     * deadline is absolute: the run ends at the first instruction boundary past it, and the
     * next run makes up for those few cycles. */
    f->run_target += (avr_cycle_count_t)us * CYCLES_PER_US;
    if (f->run_target <= avr->cycle) {
        return FIL_OK;
    }
    avr_cycle_timer_register(avr, f->run_target - avr->cycle, on_run_deadline, f);
    feed_uart(f);
    while (!f->run_done) {
        const avr_cycle_count_t before = avr->cycle;
        const int asleep = avr->state == cpu_Sleeping;
        const int state = avr_run(avr);
        if (asleep) {
            f->sleep_cycles += avr->cycle - before;
        }
        if (state == cpu_Crashed) {
            return FIL_CRASHED;
        }
        if (state == cpu_Done) {
            return FIL_DONE;
        }
    }
    return FIL_OK;
}

uint64_t fil_time_us(fil_t *f) { return f->avr->cycle / CYCLES_PER_US; }

void fil_esc_halfus(fil_t *f, int32_t out[FIL_ESC_COUNT])
{
    const avr_cycle_count_t now = f->avr->cycle;
    for (int i = 0; i < FIL_ESC_COUNT; i++) {
        const esc_pin_t *pin = &f->esc[i];
        const int stale = pin->pulses == 0 || now - pin->rise_cycle > ESC_STALE_CYCLES;
        out[i] = stale ? 0 : to_halfus(pin->width_cycles);
    }
}

int fil_esc_take_pulses(fil_t *f, int esc, uint64_t *rise_us, int32_t *halfus, int size)
{
    if (esc < 0 || esc >= FIL_ESC_COUNT) {
        return 0;
    }
    esc_pin_t *pin = &f->esc[esc];
    int n = 0;
    while (n < size && pin->log_count > 0) {
        rise_us[n] = pin->log_rise[pin->log_head] / CYCLES_PER_US;
        halfus[n] = to_halfus(pin->log_width[pin->log_head]);
        pin->log_head = (pin->log_head + 1) % FIL_PULSE_LOG;
        pin->log_count--;
        n++;
    }
    return n;
}

void fil_esc_pulses(fil_t *f, uint32_t out[FIL_ESC_COUNT])
{
    for (int i = 0; i < FIL_ESC_COUNT; i++) {
        out[i] = f->esc[i].pulses;
    }
}

int fil_peek(fil_t *f, uint32_t addr, uint8_t *out, int n)
{
    int copied = 0;
    while (copied < n && addr + (uint32_t)copied <= f->avr->ramend) {
        out[copied] = f->avr->data[addr + (uint32_t)copied];
        copied++;
    }
    return copied;
}

void fil_cycle_counts(fil_t *f, uint64_t out[2])
{
    out[0] = f->avr->cycle;
    out[1] = f->sleep_cycles;
}

void fil_compass_counts(fil_t *f, uint32_t out[3])
{
    memcpy(out, f->compass_counts, sizeof f->compass_counts);
}
