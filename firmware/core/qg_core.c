/*
 * qg_core.c -- the flight program of thesis A.4 (see qg_core.h for the contract).
 *
 * Every expression keeps the listing's evaluation order and float32 literals, so that an
 * AVR build (where double is float) and a host build with -ffp-contract=off compute the
 * same bits as simulator/firmware.py. Comments name the listing's variables.
 */
#include "qg_core.h"

#include <math.h>
#include <string.h>

/* The listing's literals (float on the AVR). */
#define QG_ADC_REF_V 3.3f
#define QG_ADC_FULL 1023.0f
#define QG_ACC_V_PER_G 0.33f
#define QG_G 9.81f
#define QG_GYRO_V_PER_DEGPS 0.0033f
#define QG_PI 3.14159265358979323846f
#define QG_180 180.0f
#define QG_100 100.0f

static const char *const qg_field_names[QG_FULL_FIELD_COUNT] = QG_FIELD_NAMES_INIT;

/* protocol.downlink.FIELD_DECIMALS */
static const uint8_t qg_field_decimals[QG_FULL_FIELD_COUNT] = QG_FIELD_DECIMALS_INIT;

/* qg_tick writes pwm1..pwm4 by one index: the generated field order must keep them adjacent. */
typedef char qg_pwm_fields_adjacent[QG_F_PWM4 == QG_F_PWM1 + 3 ? 1 : -1];

static const float qg_listing_gains[4][8] = {
    {-50.2411f, -0.0010f, 10.3008f, 29.2160f, -52.6785f, -0.0011f, 13.6871f, 28.8420f},
    {-45.4481f, 12.1344f, 0.0260f, -26.7392f, -46.7762f, 16.2633f, 0.0357f, -25.9454f},
    {-38.3183f, -0.0008f, -12.4337f, 22.1882f, -40.5667f, -0.0008f, -16.9002f, 22.1049f},
    {-45.8393f, -12.0604f, 0.0262f, -26.9735f, -47.1624f, -16.1509f, 0.0360f, -26.1643f}};

void qg_default_params(qg_params *p, int kind)
{
    int i, j;
    for (i = 0; i < 4; i++)
        for (j = 0; j < 8; j++)
            p->gains[i][j] = qg_listing_gains[i][j];
    p->servo_base_us[0] = 1254.0f;
    p->servo_base_us[1] = 1250.0f;
    p->servo_base_us[2] = 1265.0f;
    p->servo_base_us[3] = 1322.0f;
    p->period_s = 0.02f;
    p->q[0] = 0.00005f;
    p->q[1] = 0.00005f;
    p->q[2] = 0.0002f;
    p->r_acc_x = 2.0f;
    p->r_acc_y = 2.0f;
    p->r_cos = 0.005f;
    p->r_sin = 0.005f;
    p->gravity = QG_G;
    /* con = exp(-0.02/0.005) */
    p->height_lowpass = expf(-0.02f / 0.005f);
    /* thesis defect (3): `W=(Wx-sensor_value[9])/0.02` although heights come 40 ms apart */
    p->w_divisor_s = kind == QG_KIND_THESIS ? 0.02f : 0.04f;
    p->height_base_m = 0.5f;
    p->landing_armed_above_m = 0.2f;
    p->landing_cut_below_m = 0.15f;
    p->arm_max_height_ref_m = 0.05f;
    p->failsafe_step_m = 0.004f; /* 0.2 m/s for 0.02 s */
    p->range_numerator = 14883.6f;
    p->range_count_offset = 92.8f;
    p->range_offset_cm = 6.7f;
    p->ground_idle_us = 1150.0f; /* below every motor's dead zone: the rotors stand still */
    p->accel_z_offset_count = 101;
    p->failsafe_timeout_ms = 1000;
    p->header_period_ms = 5000;
    p->offset_readings = kind == QG_KIND_THESIS ? 5000 : 500;
    p->range_period_ticks = 2;
}

unsigned long qg_state_bytes(void)
{
    return (unsigned long)sizeof(qg_state);
}

int qg_init(qg_state *s, int kind)
{
    memset(s, 0, sizeof *s);
    s->kind = kind == QG_KIND_THESIS ? QG_KIND_THESIS : QG_KIND_V2;
    qg_default_params(&s->params, s->kind);
    /* thesis defect (4): `float Wx=1;`; thesis motors run from boot (`int StopEngine=1;`) */
    s->wx = s->kind == QG_KIND_THESIS ? 1.0f : 0.0f;
    s->stop_engine = s->kind == QG_KIND_THESIS ? 1 : 0;
    s->profile = QG_PROFILE_BASIC;
    s->divider = 1;
    return kind == QG_KIND_THESIS || kind == QG_KIND_V2 ? 0 : -1;
}

/* float -> int as the firmware's int conversions do for every value they can meet; NaN and
 * values beyond an AVR int saturate instead of being undefined. */
static int16_t qg_trunc_int16(float v)
{
    if (v != v)
        return 0;
    if (v <= -32768.0f)
        return -32768;
    if (v >= 32767.0f)
        return 32767;
    return (int16_t)(int)v;
}

void qg_calibrate_add(qg_state *s, const int16_t adc[QG_ADC_CHANNELS], int16_t mag_tenths)
{
    int c;
    (void)mag_tenths; /* offset_value[6], [7] are ints of |0.9 cos| < 1: always 0, unused */
    if (s->kind == QG_KIND_THESIS) {
        /* offset_value[c] = ((analogRead(pin)*0.9)+(offset_value[c]*0.1)); */
        for (c = 0; c < QG_OFFSET_CHANNELS; c++)
            s->offset_int[c] =
                qg_trunc_int16((float)adc[c] * 0.9f + (float)s->offset_int[c] * 0.1f);
    } else {
        for (c = 0; c < QG_OFFSET_CHANNELS; c++)
            s->cal_sum[c] += adc[c];
    }
    s->cal_count++;
}

void qg_calibrate_finish(qg_state *s)
{
    int c;
    if (s->kind == QG_KIND_THESIS || s->cal_count <= 0)
        return;
    for (c = 0; c < QG_OFFSET_CHANNELS; c++)
        s->offset[c] = (float)s->cal_sum[c] / (float)s->cal_count;
}

/* ---------------------------------------------------------------- uplink ring */

int qg_receive(qg_state *s, const uint8_t *data, int n)
{
    int k, stored = 0;
    for (k = 0; k < n; k++) {
        int next = (s->rx_head + 1) % QG_RX_SIZE;
        if (next != s->rx_tail) {
            s->rx[s->rx_head] = data[k];
            s->rx_head = next;
            stored++;
        } else {
            s->rx_overflow++;
        }
    }
    return stored;
}

static int rx_available(const qg_state *s)
{
    return (s->rx_head - s->rx_tail + QG_RX_SIZE) % QG_RX_SIZE;
}

static int rx_peek(const qg_state *s, int offset)
{
    return s->rx[(s->rx_tail + offset) % QG_RX_SIZE];
}

static void rx_pop(qg_state *s, int count)
{
    s->rx_tail = (s->rx_tail + count) % QG_RX_SIZE;
}

static float decode_d(int value)
{
    /* D_value_float=(float(Dvalue)-127)/12.7; */
    return ((float)value - 127.0f) / 12.7f;
}

/* ReceiveData(): at most one packet per tick; a stray byte costs the tick its packet. */
static void receive_thesis(qg_state *s)
{
    if (rx_available(s) > 2) {
        int start = rx_peek(s, 0);
        rx_pop(s, 1);
        if (start == QG_START_BYTE) {
            int var = rx_peek(s, 0);
            int value = rx_peek(s, 1);
            float d;
            rx_pop(s, 2);
            s->packets++;
            d = decode_d(value);
            switch (var) {
            case QG_VAR_ROLL:
                s->d_fi = d * QG_PI / QG_180;
                /* defect (1): no break, falls into case 2 */
                /* fall through */
            case QG_VAR_PITCH:
                s->d_teta = -d * QG_PI / QG_180;
                break;
            case QG_VAR_HEIGHT:
                s->throttle = -d / QG_100 * 5.0f;
                break;
            default:
                break;
            }
        } else {
            s->stray_bytes++;
        }
    }
}

static void handle_v2(qg_state *s, int var, int value, uint32_t t_ms)
{
    const qg_params *p = &s->params;
    float d;
    switch (var) {
    case QG_VAR_ROLL:
    case QG_VAR_PITCH:
    case QG_VAR_HEIGHT:
        s->last_packet_ms = t_ms;
        if (s->failsafe)
            return; /* latched: the descent ignores the sticks */
        d = decode_d(value);
        if (var == QG_VAR_ROLL)
            s->d_fi = d * QG_PI / QG_180;
        else if (var == QG_VAR_PITCH)
            s->d_teta = -d * QG_PI / QG_180;
        else
            s->throttle = -d / QG_100 * 5.0f;
        break;
    case QG_VAR_MOTORS:
        s->last_packet_ms = t_ms;
        if (value == QG_MOTORS_KILL) {
            s->stop_engine = 0;
            s->kill_latched = 1;
            s->failsafe = 0;
        } else if (value == QG_MOTORS_ARM) {
            float h_ref;
            if (s->stop_engine)
                return; /* already armed: keep the landing cut armed */
            h_ref = p->height_base_m + s->throttle;
            if (s->failsafe || h_ref > p->arm_max_height_ref_m) {
                s->arm_refused++;
                return;
            }
            s->stop_engine = 1;
            s->kill_latched = 0;
            s->landing_armed = 0;
            s->landed = 0;
        } else {
            s->bad_value++;
        }
        break;
    case QG_VAR_HEARTBEAT:
        s->last_packet_ms = t_ms;
        break;
    case QG_VAR_PROFILE:
        s->last_packet_ms = t_ms;
        if (value == QG_PROFILE_BASIC) {
            s->profile = QG_PROFILE_BASIC;
        } else if (value == QG_PROFILE_FULL) {
            s->profile = QG_PROFILE_FULL;
            s->header_pending = 1;
        } else {
            s->bad_value++;
        }
        break;
    case QG_VAR_DIVIDER:
        s->last_packet_ms = t_ms;
        if (value >= 1 && value <= QG_DIVIDER_MAX)
            s->divider = value;
        else
            s->bad_value++;
        break;
    default:
        s->unknown_var++;
        break;
    }
}

/* Every complete packet in the ring; 255 is never a VAR or a VALUE, so resynchronise on it. */
static void receive_v2(qg_state *s, uint32_t t_ms)
{
    for (;;) {
        int n = rx_available(s);
        int var, value;
        if (n == 0)
            return;
        if (rx_peek(s, 0) != QG_START_BYTE) {
            rx_pop(s, 1);
            s->stray_bytes++;
            continue;
        }
        if (n < 2)
            return;
        var = rx_peek(s, 1);
        if (var == QG_START_BYTE) {
            rx_pop(s, 1);
            s->stray_bytes++;
            continue;
        }
        if (n < 3)
            return;
        value = rx_peek(s, 2);
        if (value == QG_START_BYTE) {
            rx_pop(s, 2);
            s->stray_bytes += 2;
            continue;
        }
        rx_pop(s, 3);
        s->packets++;
        handle_v2(s, var, value, t_ms);
    }
}

/* ---------------------------------------------------------------- estimator */

/* v2: armed, the stick down (h_ref where ARM is accepted) and below the landing cut's height:
 * the feet carry the vehicle, and the LQR's height error would command nearly hover thrust
 * into the floor. The landing cut ran first: a landed vehicle is already stopped. */
static void on_ground(qg_state *s)
{
    const qg_params *p = &s->params;
    const float h_ref = p->height_base_m + s->throttle;
    s->on_ground = s->stop_engine && h_ref <= p->arm_max_height_ref_m &&
                   s->sv[9] < p->landing_cut_below_m;
}

/* On the ground (v2, the previous tick's decision) the roll and pitch filters predict no
 * motion and add no process noise: the feet hold the attitude, the rotors' vibration is all
 * the sensors see, and the flight tuning would pass it into the estimate; the gain then falls
 * as 1/n and the estimate becomes the accelerometers' mean. psi is filtered as in flight. */
static void ekf(qg_state *s)
{
    const qg_params *pr = &s->params;
    const float g = pr->gravity;
    const float c01 = -g, c10 = g; /* C[0][1], C[1][0] */
    const float tin = pr->period_s;
    float x0 = s->x[0], x1 = s->x[1], x2 = s->x[2];
    float y06, y07, x02, xu0, xu1, xu2, p2_00, p2_11, p2_22, c62, c72;
    float t00, t11, temp1, temp2, temp3, temp4, det, t66, t67, t76, t77;
    float kk10, kk01, kk26, kk27, psi_factor;

    y06 = cosf(x2); /* Y_0[6]=cos(X[2]); */
    y07 = -sinf(x2);
    x02 = x2;
    if (s->on_ground) {
        xu0 = x0;
        xu1 = x1;
        p2_00 = s->p[0];
        p2_11 = s->p[1];
    } else {
        xu0 = x0 + tin * s->sv[3]; /* X_update */
        xu1 = x1 + tin * s->sv[4];
        p2_00 = s->p[0] + pr->q[0]; /* Matrix_Add(P,Q,P2) */
        p2_11 = s->p[1] + pr->q[1];
    }
    xu2 = x2 + tin * s->sv[5];
    p2_22 = s->p[2] + pr->q[2];
    c62 = -sinf(xu2);
    c72 = -cosf(xu2);
    t00 = 1.0f / (p2_11 * g * g + pr->r_acc_x);
    t11 = 1.0f / (p2_00 * g * g + pr->r_acc_y);
    temp1 = p2_22 * c62 * c62 + pr->r_cos;
    temp2 = p2_22 * c62 * c72;
    temp3 = p2_22 * c62 * c72;
    temp4 = p2_22 * c72 * c72 + pr->r_sin;
    det = temp1 * temp4 - temp3 * temp2;
    t66 = temp4 / det;
    t67 = -temp3 / det;
    t76 = -temp2 / det;
    t77 = temp1 / det;
    kk10 = c01 * t00 * p2_11;
    kk01 = c10 * t11 * p2_00;
    kk26 = (c62 * t66 + c72 * t76) * p2_22;
    kk27 = (c62 * t67 + c72 * t77) * p2_22;
    s->x[0] = xu0 + kk01 * (s->sv[1] - xu0 * c10);
    s->x[1] = xu1 + kk10 * (s->sv[0] - xu1 * c01);
    s->x[2] = xu2 + kk26 * (s->sv[6] - (xu2 - x02) * c62 - y06) +
              kk27 * (s->sv[7] - (xu2 - x02) * c72 - y07);
    s->p[0] = (1.0f - kk01 * c10) * p2_00;
    s->p[1] = (1.0f - kk10 * c01) * p2_11;
    psi_factor = 1.0f - c62 * kk26 - c72 * kk27;
    /* defect (2): the thesis multiplies the old P[2][2] (0 from boot on), not P2[2][2] */
    s->p[2] = psi_factor * (s->kind == QG_KIND_THESIS ? s->p[2] : p2_22);
    s->psi_gain = c62 * kk26 + c72 * kk27;
}

static void failsafe(qg_state *s, uint32_t t_ms)
{
    const qg_params *p = &s->params;
    if (s->stop_engine && !s->failsafe &&
        (uint32_t)(t_ms - s->last_packet_ms) >= (uint32_t)p->failsafe_timeout_ms) {
        s->failsafe = 1;
        s->landing_armed = 1;
        s->d_fi = 0.0f;
        s->d_teta = 0.0f;
    }
    if (s->failsafe) {
        float thr = s->throttle - p->failsafe_step_m;
        if (p->height_base_m + thr < 0.0f)
            thr = -p->height_base_m;
        s->throttle = thr;
    }
}

static int telemetry_flags(qg_state *s, uint32_t t_ms)
{
    int flags;
    s->ticks_since_line++;
    if (s->ticks_since_line < s->divider)
        return 0;
    s->ticks_since_line = 0;
    if (s->profile != QG_PROFILE_FULL)
        return QG_FLAG_BASIC;
    flags = QG_FLAG_FULL;
    if (s->header_pending ||
        (uint32_t)(t_ms - s->last_header_ms) >= (uint32_t)s->params.header_period_ms) {
        flags |= QG_FLAG_HEADER;
        s->header_pending = 0;
        s->last_header_ms = t_ms;
    }
    return flags;
}

int qg_tick(qg_state *s, uint32_t t_ms, const int16_t adc[QG_ADC_CHANNELS], int16_t mag_tenths,
            int16_t servo_us[4], float telemetry[QG_FULL_FIELD_COUNT])
{
    const qg_params *pr = &s->params;
    const int thesis = s->kind == QG_KIND_THESIS;
    float d0, d1, d2, d3, d4, d5, mag_rad, h, w, e_h, e_phi, e_theta, stop;
    int i;

    /* sensor_value[0..5] */
    if (thesis) {
        d0 = (float)(adc[0] - s->offset_int[0]);
        d1 = (float)(-adc[1] + s->offset_int[1]);
        d2 = (float)(adc[2] - s->offset_int[2] + pr->accel_z_offset_count);
        d3 = (float)(adc[3] - s->offset_int[3]);
        d4 = (float)(adc[4] - s->offset_int[4]);
        d5 = (float)(-adc[5] + s->offset_int[5]);
    } else {
        d0 = (float)adc[0] - s->offset[0];
        d1 = (float)(-adc[1]) + s->offset[1];
        d2 = ((float)adc[2] - s->offset[2]) + (float)pr->accel_z_offset_count;
        d3 = (float)adc[3] - s->offset[3];
        d4 = (float)adc[4] - s->offset[4];
        d5 = (float)(-adc[5]) + s->offset[5];
    }
    s->sv[0] = d0 * QG_ADC_REF_V / QG_ADC_FULL / QG_ACC_V_PER_G * QG_G;
    s->sv[1] = d1 * QG_ADC_REF_V / QG_ADC_FULL / QG_ACC_V_PER_G * QG_G;
    s->sv[2] = d2 * QG_ADC_REF_V / QG_ADC_FULL / QG_ACC_V_PER_G * QG_G;
    s->sv[3] = d3 * QG_ADC_REF_V / QG_ADC_FULL / QG_GYRO_V_PER_DEGPS * QG_PI / QG_180;
    s->sv[4] = d4 * QG_ADC_REF_V / QG_ADC_FULL / QG_GYRO_V_PER_DEGPS * QG_PI / QG_180;
    s->sv[5] = d5 * QG_ADC_REF_V / QG_ADC_FULL / QG_GYRO_V_PER_DEGPS * QG_PI / QG_180;
    s->heading_deg = mag_tenths / 10; /* int(magReading/10) */
    mag_rad = (float)s->heading_deg * QG_PI / QG_180;
    s->sv[6] = cosf(mag_rad);
    s->sv[7] = sinf(mag_rad);
    s->sv[8] = 0.0f;

    /* height and the high-pass W, every other tick (`flag`) */
    if (s->range_phase == 0) {
        float con = pr->height_lowpass;
        h = ((pr->range_numerator / ((float)adc[6] + pr->range_count_offset)) -
             pr->range_offset_cm) /
            QG_100;
        s->sv[9] = h;
        if (!thesis && !s->wx_started) {
            s->wx = h;
            s->wx_started = 1;
        }
        s->w = (s->wx - h) / pr->w_divisor_s;
        s->wx = con * s->wx + (1.0f - con) * h;
    }
    /* `flag=!flag;` for the listing's 2 ticks */
    if (++s->range_phase >= pr->range_period_ticks) /* no division on the AVR */
        s->range_phase = 0;

    /* landing cut */
    h = s->sv[9];
    if (h > pr->landing_armed_above_m)
        s->landing_armed = 1;
    if (s->landing_armed == 1 && h < pr->landing_cut_below_m) {
        if (s->stop_engine)
            s->landed = 1;
        s->stop_engine = 0;
    }

    ekf(s);

    if (thesis) {
        receive_thesis(s);
    } else {
        receive_v2(s, t_ms);
        failsafe(s, t_ms);
        on_ground(s);
    }

    /* LQR: PWMi = sum_j K_ij e_j in the listing's order; servo = (base - PWMi) * StopEngine */
    w = s->w;
    e_h = -s->sv[9] + pr->height_base_m + s->throttle;
    e_phi = s->x[0] - s->d_fi;
    e_theta = s->x[1] - s->d_teta;
    stop = (float)s->stop_engine;
    for (i = 0; i < 4; i++) {
        const float *k = pr->gains[i];
        float pwm;
        if (s->on_ground) {
            servo_us[i] = qg_trunc_int16(pr->ground_idle_us * stop);
            s->servo_us[i] = servo_us[i];
            continue;
        }
        pwm = k[0] * w;
        pwm = pwm + k[1] * s->sv[3];
        pwm = pwm + k[2] * s->sv[4];
        pwm = pwm + k[3] * s->sv[5];
        pwm = pwm + k[4] * e_h;
        pwm = pwm + k[5] * e_phi;
        pwm = pwm + k[6] * e_theta;
        pwm = pwm + k[7] * s->x[2];
        servo_us[i] = qg_trunc_int16((pr->servo_base_us[i] - pwm) * stop);
        s->servo_us[i] = servo_us[i];
    }

    telemetry[QG_F_T_MS] = (float)t_ms;
    telemetry[QG_F_ARMED] = (float)s->stop_engine;
    telemetry[QG_F_PHI] = s->x[0];
    telemetry[QG_F_THETA] = s->x[1];
    telemetry[QG_F_PSI] = s->x[2];
    telemetry[QG_F_Z] = s->sv[9];
    telemetry[QG_F_W] = w;
    telemetry[QG_F_P] = s->sv[3];
    telemetry[QG_F_Q] = s->sv[4];
    telemetry[QG_F_R] = s->sv[5];
    telemetry[QG_F_AX] = s->sv[0];
    telemetry[QG_F_AY] = s->sv[1];
    telemetry[QG_F_AZ] = s->sv[2];
    telemetry[QG_F_HEADING] = (float)s->heading_deg;
    for (i = 0; i < 4; i++)
        telemetry[QG_F_PWM1 + i] = (float)servo_us[i];
    telemetry[QG_F_PHI_REF] = s->d_fi;
    telemetry[QG_F_THETA_REF] = s->d_teta;
    telemetry[QG_F_Z_REF] = pr->height_base_m + s->throttle;

    s->ticks++;
    if (thesis)
        return QG_FLAG_BASIC;
    return telemetry_flags(s, t_ms);
}

/* ---------------------------------------------------------------- formatting */

/* Appends text to out[*len..size); returns 0, or -1 when it does not fit. */
static int put_bytes(char *out, int size, int *len, const char *text, int n)
{
    if (*len + n > size)
        return -1;
    memcpy(out + *len, text, (size_t)n);
    *len += n;
    return 0;
}

static int put_str(char *out, int size, int *len, const char *text)
{
    return put_bytes(out, size, len, text, (int)strlen(text));
}

static int put_ulong(char *out, int size, int *len, unsigned long v)
{
    char digits[24];
    int n = (int)sizeof digits;
    unsigned int low;
    /* 32-bit division is a slow library call on the AVR: only the digits above 16 bits
     * need it (a full line has about 120 digits, nearly all below 65536). */
    while (v > 0xFFFFUL) {
        digits[--n] = (char)('0' + (int)(v % 10UL));
        v /= 10UL;
    }
    low = (unsigned int)v;
    do {
        digits[--n] = (char)('0' + (int)(low % 10u));
        low /= 10u;
    } while (low != 0u);
    return put_bytes(out, size, len, digits + n, (int)sizeof digits - n);
}

/* Print::printFloat(number, digits) of the Arduino core, in float. */
static int put_arduino_float(char *out, int size, int *len, float number, int digits)
{
    float rounding = 0.5f, remainder;
    unsigned long int_part;
    int i;
    if (number != number)
        return put_str(out, size, len, "nan");
    if (isinf(number))
        return put_str(out, size, len, "inf");
    if (number > 4294967040.0f || number < -4294967040.0f)
        return put_str(out, size, len, "ovf");
    if (number < 0.0f) {
        if (put_str(out, size, len, "-"))
            return -1;
        number = -number;
    }
    for (i = 0; i < digits; i++)
        rounding /= 10.0f;
    number += rounding;
    int_part = (unsigned long)number;
    remainder = number - (float)int_part;
    if (put_ulong(out, size, len, int_part))
        return -1;
    if (digits > 0 && put_str(out, size, len, "."))
        return -1;
    for (i = 0; i < digits; i++) {
        unsigned int to_print;
        remainder *= 10.0f;
        to_print = (unsigned int)remainder;
        if (put_ulong(out, size, len, to_print))
            return -1;
        remainder -= (float)to_print;
    }
    return 0;
}

/* protocol.downlink.format_value: n = lroundf(x * 10^d), printed with integers. */
static int put_fixed(char *out, int size, int *len, float x, int decimals)
{
    static const float scale_f[7] = {1.0f, 10.0f, 100.0f, 1000.0f, 10000.0f, 100000.0f,
                                     1000000.0f};
    static const long scale_l[7] = {1L, 10L, 100L, 1000L, 10000L, 100000L, 1000000L};
    long n;
    unsigned long mag, whole, frac;
    int i;
    char frac_digits[8];
    float scaled = decimals == 0 ? x : x * scale_f[decimals];
    /* NaN, infinite, or beyond the AVR's 32-bit long, where lroundf is undefined */
    if (!(scaled < 2147483648.0f && scaled > -2147483648.0f))
        return put_str(out, size, len, "nan");
    n = lroundf(scaled);
    if (n < 0 && put_str(out, size, len, "-"))
        return -1;
    mag = n < 0 ? (unsigned long)(-(n + 1)) + 1UL : (unsigned long)n;
    if (decimals == 0)
        return put_ulong(out, size, len, mag);
    if (mag <= 0xFFFFUL && scale_l[decimals] <= 0xFFFFL) { /* 16-bit division on the AVR */
        unsigned int low = (unsigned int)mag, scale = (unsigned int)scale_l[decimals];
        whole = (unsigned long)(low / scale);
        frac = (unsigned long)(low % scale);
    } else {
        whole = mag / (unsigned long)scale_l[decimals];
        frac = mag % (unsigned long)scale_l[decimals];
    }
    if (put_ulong(out, size, len, whole) || put_str(out, size, len, "."))
        return -1;
    for (i = decimals - 1; i >= 0; i--) {
        if (frac > 0xFFFFUL) { /* 32-bit division only while needed, as in put_ulong */
            frac_digits[i] = (char)('0' + (int)(frac % 10UL));
            frac /= 10UL;
        } else {
            unsigned int low = (unsigned int)frac;
            frac_digits[i] = (char)('0' + (int)(low % 10u));
            frac = (unsigned long)(low / 10u);
        }
    }
    return put_bytes(out, size, len, frac_digits, decimals);
}

int qg_format_float(float value, int digits, char *out, int size)
{
    int len = 0;
    return put_arduino_float(out, size, &len, value, digits) ? -1 : len;
}

int qg_format_basic(float height_m, float w_mps, char *out, int size)
{
    int len = 0;
    if (put_arduino_float(out, size, &len, height_m, 2) || put_str(out, size, &len, ",") ||
        put_arduino_float(out, size, &len, w_mps, 2) || put_str(out, size, &len, "\r\n"))
        return -1;
    return len;
}

/* `*HH` (XOR of every byte of the line so far, two upper-case hex digits) and "\r\n". */
static int put_checksum_end(char *out, int size, int *len)
{
    static const char hex[] = "0123456789ABCDEF";
    unsigned char sum = 0;
    char tail[3];
    int i;
    for (i = 0; i < *len; i++)
        sum ^= (unsigned char)out[i];
    tail[0] = '*';
    tail[1] = hex[sum >> 4];
    tail[2] = hex[sum & 0x0F];
    if (put_bytes(out, size, len, tail, 3) || put_str(out, size, len, "\r\n"))
        return -1;
    return 0;
}

int qg_format_fields_header(char *out, int size)
{
    int len = 0, i;
    if (put_str(out, size, &len, "#fields"))
        return -1;
    for (i = 0; i < QG_FULL_FIELD_COUNT; i++)
        if (put_str(out, size, &len, ",") || put_str(out, size, &len, qg_field_names[i]))
            return -1;
    if (put_checksum_end(out, size, &len))
        return -1;
    return len;
}

int qg_format_full(const float telemetry[QG_FULL_FIELD_COUNT], char *out, int size)
{
    int len = 0, i;
    for (i = 0; i < QG_FULL_FIELD_COUNT; i++) {
        if (i > 0 && put_str(out, size, &len, ","))
            return -1;
        if (put_fixed(out, size, &len, telemetry[i], qg_field_decimals[i]))
            return -1;
    }
    if (put_checksum_end(out, size, &len))
        return -1;
    return len;
}

int qg_format_line(int flags, const float telemetry[QG_FULL_FIELD_COUNT], char *out, int size)
{
    int len = 0, n;
    if (flags & QG_FLAG_HEADER) {
        n = qg_format_fields_header(out, size);
        if (n < 0)
            return -1;
        len = n;
    }
    if (flags & QG_FLAG_FULL) {
        n = qg_format_full(telemetry, out + len, size - len);
        if (n < 0)
            return -1;
        len += n;
    }
    if (flags & QG_FLAG_BASIC) {
        n = qg_format_basic(telemetry[5], telemetry[6], out + len, size - len);
        if (n < 0)
            return -1;
        len += n;
    }
    return len;
}
