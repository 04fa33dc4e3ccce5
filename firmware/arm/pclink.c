/* The PC link: telemetry out, parameter commands in (mirrors firmware/pclink.py). */
#include "pclink.h"

static const uint8_t PC_LEN[256] = {[PC_T_TELEMETRY] = PC_TELEMETRY_LEN, [PC_T_PARAM_SET] = 6,
                                    [PC_T_PARAM_GET] = 2, [PC_T_ACK] = 10, [PC_T_NACK] = 7};
enum { NACK_UNKNOWN_ID = 1, NACK_OUT_OF_RANGE, NACK_BAD_LENGTH, NACK_BAD_CRC, NACK_UNKNOWN_TYPE, NACK_QUEUE_FULL };

/* CRC-16/CCITT-FALSE, a byte at a time (the table of poly 0x1021: crc_table[i] = the CRC
   register after shifting i << 8 through eight steps) */
static const uint16_t crc_table[256] = {
    0x0000, 0x1021, 0x2042, 0x3063, 0x4084, 0x50A5, 0x60C6, 0x70E7,
    0x8108, 0x9129, 0xA14A, 0xB16B, 0xC18C, 0xD1AD, 0xE1CE, 0xF1EF,
    0x1231, 0x0210, 0x3273, 0x2252, 0x52B5, 0x4294, 0x72F7, 0x62D6,
    0x9339, 0x8318, 0xB37B, 0xA35A, 0xD3BD, 0xC39C, 0xF3FF, 0xE3DE,
    0x2462, 0x3443, 0x0420, 0x1401, 0x64E6, 0x74C7, 0x44A4, 0x5485,
    0xA56A, 0xB54B, 0x8528, 0x9509, 0xE5EE, 0xF5CF, 0xC5AC, 0xD58D,
    0x3653, 0x2672, 0x1611, 0x0630, 0x76D7, 0x66F6, 0x5695, 0x46B4,
    0xB75B, 0xA77A, 0x9719, 0x8738, 0xF7DF, 0xE7FE, 0xD79D, 0xC7BC,
    0x48C4, 0x58E5, 0x6886, 0x78A7, 0x0840, 0x1861, 0x2802, 0x3823,
    0xC9CC, 0xD9ED, 0xE98E, 0xF9AF, 0x8948, 0x9969, 0xA90A, 0xB92B,
    0x5AF5, 0x4AD4, 0x7AB7, 0x6A96, 0x1A71, 0x0A50, 0x3A33, 0x2A12,
    0xDBFD, 0xCBDC, 0xFBBF, 0xEB9E, 0x9B79, 0x8B58, 0xBB3B, 0xAB1A,
    0x6CA6, 0x7C87, 0x4CE4, 0x5CC5, 0x2C22, 0x3C03, 0x0C60, 0x1C41,
    0xEDAE, 0xFD8F, 0xCDEC, 0xDDCD, 0xAD2A, 0xBD0B, 0x8D68, 0x9D49,
    0x7E97, 0x6EB6, 0x5ED5, 0x4EF4, 0x3E13, 0x2E32, 0x1E51, 0x0E70,
    0xFF9F, 0xEFBE, 0xDFDD, 0xCFFC, 0xBF1B, 0xAF3A, 0x9F59, 0x8F78,
    0x9188, 0x81A9, 0xB1CA, 0xA1EB, 0xD10C, 0xC12D, 0xF14E, 0xE16F,
    0x1080, 0x00A1, 0x30C2, 0x20E3, 0x5004, 0x4025, 0x7046, 0x6067,
    0x83B9, 0x9398, 0xA3FB, 0xB3DA, 0xC33D, 0xD31C, 0xE37F, 0xF35E,
    0x02B1, 0x1290, 0x22F3, 0x32D2, 0x4235, 0x5214, 0x6277, 0x7256,
    0xB5EA, 0xA5CB, 0x95A8, 0x8589, 0xF56E, 0xE54F, 0xD52C, 0xC50D,
    0x34E2, 0x24C3, 0x14A0, 0x0481, 0x7466, 0x6447, 0x5424, 0x4405,
    0xA7DB, 0xB7FA, 0x8799, 0x97B8, 0xE75F, 0xF77E, 0xC71D, 0xD73C,
    0x26D3, 0x36F2, 0x0691, 0x16B0, 0x6657, 0x7676, 0x4615, 0x5634,
    0xD94C, 0xC96D, 0xF90E, 0xE92F, 0x99C8, 0x89E9, 0xB98A, 0xA9AB,
    0x5844, 0x4865, 0x7806, 0x6827, 0x18C0, 0x08E1, 0x3882, 0x28A3,
    0xCB7D, 0xDB5C, 0xEB3F, 0xFB1E, 0x8BF9, 0x9BD8, 0xABBB, 0xBB9A,
    0x4A75, 0x5A54, 0x6A37, 0x7A16, 0x0AF1, 0x1AD0, 0x2AB3, 0x3A92,
    0xFD2E, 0xED0F, 0xDD6C, 0xCD4D, 0xBDAA, 0xAD8B, 0x9DE8, 0x8DC9,
    0x7C26, 0x6C07, 0x5C64, 0x4C45, 0x3CA2, 0x2C83, 0x1CE0, 0x0CC1,
    0xEF1F, 0xFF3E, 0xCF5D, 0xDF7C, 0xAF9B, 0xBFBA, 0x8FD9, 0x9FF8,
    0x6E17, 0x7E36, 0x4E55, 0x5E74, 0x2E93, 0x3EB2, 0x0ED1, 0x1EF0,
};

uint16_t pc_crc16(const uint8_t *d, int n)
{
    uint16_t crc = 0xFFFF;
    int i;
    for (i = 0; i < n; i++)
        crc = (uint16_t)(crc << 8) ^ crc_table[(crc >> 8) ^ d[i]];
    return crc;
}

static uint8_t *put(uint8_t *p, uint32_t v, int n)
{
    int i;
    for (i = 0; i < n; i++)
        *p++ = (uint8_t)(v >> (8 * i));
    return p;
}

static int32_t get32(const uint8_t *p) { return (int32_t)((uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24); }

/* A frame around a payload already at out + 4. */
static int frame(uint8_t *out, int type, int len)
{
    uint16_t crc;
    out[0] = 0xA5;
    out[1] = 0x5A;
    out[2] = (uint8_t)type;
    out[3] = (uint8_t)len;
    crc = pc_crc16(out + 2, len + 2);
    put(out + 4 + len, crc, 2);
    return 4 + len + 2;
}

static int nack_frame(uint8_t *out, int seq, int id, int reason, int32_t value)
{
    uint8_t *p = out + 4;
    *p++ = (uint8_t)seq;
    *p++ = (uint8_t)id;
    *p++ = (uint8_t)reason;
    put(p, (uint32_t)value, 4);
    return frame(out, PC_T_NACK, 7);
}

static int nack(pc_link_t *l, uint8_t *out, int seq, int id, int reason, int32_t value)
{
    l->cmd_refused++;
    return nack_frame(out, seq, id, reason, value);
}

static int ack(pc_link_t *l, uint8_t *out, int seq, int id, int32_t value, uint32_t cycle)
{
    uint8_t *p = out + 4;
    l->cmd_ok++;
    *p++ = (uint8_t)seq;
    *p++ = (uint8_t)id;
    p = put(p, (uint32_t)value, 4);
    put(p, cycle, 4);
    return frame(out, PC_T_ACK, 10);
}

/* A damaged or excess frame: its own NACK for the first PC_OWN_NACKS of a cycle, then counted
 * for the cycle's one NACK_MORE_REFUSED (bounded replies: a flood cannot delay the telemetry). */
static void damaged(pc_link_t *l, int reason, int seq, int id, int32_t value)
{
    if (l->ndamaged < PC_OWN_NACKS * PC_NACK_LEN) {
        l->ndamaged += nack(l, l->damaged + l->ndamaged, seq, id, reason, value);
    } else {
        l->cmd_refused++;
        l->more++;
    }
}

/* Forget the first k bytes held. */
static void drop(pc_link_t *l, int k)
{
    int i;
    for (i = k; i < l->n; i++)
        l->buf[i - k] = l->buf[i];
    l->n -= k;
}

/* The held bytes as firmware/pclink.py's PcLinkStreamDecoder scans them: at each position a
 * sync pair, a header of a known type with that type's LEN, a whole frame with a good CRC; any
 * of them failing costs that one byte (with a NACK for a bad header or CRC) and the scan resumes
 * at the next, so a false sync never costs a real frame. A frame of the board's own types (an
 * echo) is taken whole and ignored. */
static void scan(pc_link_t *l)
{
    for (;;) {
        int want, type;
        int32_t value;
        if (l->n == 0)
            return;
        if (l->buf[0] != 0xA5) {
            drop(l, 1);
            continue;
        }
        if (l->n < 2)
            return;
        if (l->buf[1] != 0x5A) {
            drop(l, 1);
            continue;
        }
        if (l->n < 4)
            return;
        type = l->buf[2];
        want = PC_LEN[type];
        if (want == 0 || l->buf[3] != want) {
            damaged(l, want == 0 ? NACK_UNKNOWN_TYPE : NACK_BAD_LENGTH, 0xFF, 0xFF, 0);
            drop(l, 1);
            continue;
        }
        if (l->n < 4 + want + 2)
            return;
        value = type == PC_T_PARAM_SET ? get32(l->buf + 6) : 0;
        if (pc_crc16(l->buf + 2, want + 2) != (uint16_t)(l->buf[4 + want] | l->buf[5 + want] << 8)) {
            if (type == PC_T_PARAM_SET || type == PC_T_PARAM_GET)
                damaged(l, NACK_BAD_CRC, l->buf[4], l->buf[5], value);
            else
                damaged(l, NACK_BAD_CRC, 0xFF, 0xFF, 0);
            drop(l, 1);
            continue;
        }
        if (type == PC_T_PARAM_SET || type == PC_T_PARAM_GET) {
            if (l->npending >= PC_QUEUE_DEPTH) {
                damaged(l, NACK_QUEUE_FULL, l->buf[4], l->buf[5], value);
            } else {
                l->pending[l->npending].type = (uint8_t)type;
                l->pending[l->npending].seq = l->buf[4];
                l->pending[l->npending].id = l->buf[5];
                l->pending[l->npending].value = value;
                l->npending++;
            }
        }
        drop(l, 4 + want + 2);
    }
}

void pc_rx_byte(pc_link_t *l, uint8_t b)
{
    l->buf[l->n++] = b;
    scan(l);
}

int pc_apply(pc_link_t *l, qc_state_t *s, uint8_t *out, int *applied)
{
    int n = 0, i, why;
    uint32_t first = s->cycle + 1u;
    *applied = 0;
    for (i = 0; i < l->ndamaged; i++)
        out[n++] = l->damaged[i];
    l->ndamaged = 0;
    if (l->more)
        n += nack_frame(out + n, 0xFF, 0xFF, PC_NACK_MORE_REFUSED, (int32_t)(l->more > 0x7FFFFFFFu ? 0x7FFFFFFFu : l->more));
    l->more = 0;
    for (i = 0; i < l->npending; i++) {
        const pc_cmd_t *c = &l->pending[i];
        if (c->type == PC_T_PARAM_GET) {
            if (c->id > 0 && c->id < QC_N_PARAMS && QC_P_KNOWN[c->id])
                n += ack(l, out + n, c->seq, c->id, s->params[c->id], first);
            else
                n += nack(l, out + n, c->seq, c->id, NACK_UNKNOWN_ID, 0);
            continue;
        }
        why = qc_set_param(s, c->id, c->value);
        if (why == 0) {
            (*applied)++;
            n += ack(l, out + n, c->seq, c->id, c->value, first);
        } else {
            n += nack(l, out + n, c->seq, c->id, why == 1 ? NACK_UNKNOWN_ID : NACK_OUT_OF_RANGE, c->value);
        }
    }
    l->npending = 0;
    return n;
}

/* Saturated to the field, never wrapped (pclink.encode_telemetry). */
static uint32_t sat_u(int64_t v, uint32_t hi) { return v < 0 ? 0u : v > hi ? hi : (uint32_t)v; }

int pc_telemetry(const pc_link_t *l, const pc_cycle_t *c, uint8_t *out)
{
    const int32_t *o = c->out, *in = c->in;
    uint8_t *p = out + 4;
    int k;
    uint32_t status = (uint32_t)(in[QC_IN_IMU_STATUS] & 3) | (uint32_t)(in[QC_IN_SONAR_STATUS] & 3) << 2 |
                      (uint32_t)(in[QC_IN_IR_STATUS] & 3) << 4 | (uint32_t)(in[QC_IN_RC_STATUS] & 3) << 6;
    p = put(p, (uint32_t)o[QC_OUT_CYCLE], 4);
    p = put(p, sat_u(o[QC_OUT_MODE], 0xFF), 1);
    p = put(p, sat_u(o[QC_OUT_Z_SRC], 0xFF), 1);
    p = put(p, sat_u(o[QC_OUT_FLAGS], 0xFFFF), 2);
    p = put(p, (uint32_t)in[QC_IN_ROLL_Q20], 4);
    p = put(p, (uint32_t)in[QC_IN_PITCH_Q20], 4);
    p = put(p, (uint32_t)in[QC_IN_YAW_Q20], 4);
    p = put(p, sat_u(in[QC_IN_SONAR_CM], 0xFFFF), 2);
    p = put(p, sat_u(in[QC_IN_IR_CODE], 0xFFFF), 2);
    for (k = QC_IN_RC1_US; k <= QC_IN_RC5_US; k++)
        p = put(p, sat_u(in[k], 0xFFFF), 2);
    p = put(p, status, 1);
    p = put(p, (uint32_t)in[QC_IN_OC_ALARM] & 0xFF, 1);
    for (k = QC_OUT_REF_ROLL_Q20; k <= QC_OUT_Z_Q16; k++) /* refs, P/I/D, U1..U4, z: int32 in wire order */
        p = put(p, (uint32_t)o[k], 4);
    for (k = QC_OUT_CODE1; k <= QC_OUT_CODE4; k++)
        p = put(p, sat_u(o[k], 0xFF), 1);
    p = put(p, sat_u(c->t_acq_us, 0xFFFF), 2);
    p = put(p, sat_u(c->t_ctrl_us, 0xFFFF), 2);
    p = put(p, sat_u(c->t_pc_us, 0xFFFF), 2);
    for (k = QC_OUT_IMU_ERRORS; k <= QC_OUT_RC_ERRORS; k++)
        p = put(p, sat_u(o[k], 0xFFFF), 2);
    p = put(p, sat_u(c->overruns, 0xFFFF), 2);
    p = put(p, sat_u(c->imu_missed, 0xFFFF), 2);
    p = put(p, sat_u(l->cmd_ok, 0xFFFF), 2);
    put(p, sat_u(l->cmd_refused, 0xFFFF), 2);
    return frame(out, PC_T_TELEMETRY, PC_TELEMETRY_LEN);
}
