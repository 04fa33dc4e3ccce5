/* The PC link on UART1 (docs/wire-formats.md "PC link", firmware/pclink.py):
 * 0xA5 0x5A TYPE LEN PAYLOAD CRC16 (CCITT-FALSE over TYPE LEN PAYLOAD, little-endian). */
#ifndef QF_PCLINK_H
#define QF_PCLINK_H

#include <stdint.h>

#include "../c/controller.h"

#define PC_T_TELEMETRY 0x01
#define PC_T_PARAM_SET 0x10
#define PC_T_PARAM_GET 0x11
#define PC_T_ACK 0x20
#define PC_T_NACK 0x21
#define PC_TELEMETRY_LEN 150
#define PC_FRAME_MAX (4 + PC_TELEMETRY_LEN + 2)
#define PC_QUEUE_DEPTH 8
#define PC_OWN_NACKS 2 /* damaged or excess frames a cycle answers one by one (pclink.OWN_NACKS) */
#define PC_NACK_MORE_REFUSED 7 /* one NACK for the rest: value = how many (pclink.NACK_MORE_REFUSED) */
#define PC_NACK_LEN 13 /* a NACK frame: sync, type, LEN, seq, id, reason, value, CRC */
/* A cycle's replies: an answer per queued command, the own NACKs and one NACK_MORE_REFUSED
 * (8 x 16 + 3 x 13 = 167 bytes); ACK frames are 16 bytes. */
#define PC_REPLY_MAX (PC_QUEUE_DEPTH * 16 + (PC_OWN_NACKS + 1) * PC_NACK_LEN)

typedef struct {
    uint8_t type, seq, id;
    int32_t value;
} pc_cmd_t;

typedef struct {
    uint8_t buf[PC_FRAME_MAX]; /* the frame being received, from its sync (an echo of a board-type
                                  frame too: its CRC decides whether it is one) */
    int n;                     /* bytes held */
    pc_cmd_t pending[PC_QUEUE_DEPTH];
    int npending;
    uint8_t damaged[PC_OWN_NACKS * PC_NACK_LEN]; /* NACKs of damaged or excess frames since the
                                                    boundary, one by one, sent at the next */
    int ndamaged;  /* their bytes */
    uint32_t more; /* the ones after those, answered by one NACK_MORE_REFUSED */
    uint32_t cmd_ok, cmd_refused;
} pc_link_t;

/* The cycle's values the telemetry frame carries besides the controller's outputs. */
typedef struct {
    const int32_t *in;  /* the controller's inputs (QC_IN_*) */
    const int32_t *out; /* its outputs (QC_OUT_*) */
    uint32_t t_acq_us, t_ctrl_us, t_pc_us, overruns, imu_missed;
} pc_cycle_t;

uint16_t pc_crc16(const uint8_t *d, int n);
void pc_rx_byte(pc_link_t *l, uint8_t b);                             /* UART1 RX ISR */
int pc_apply(pc_link_t *l, qc_state_t *s, uint8_t *out, int *applied); /* cycle boundary: reply bytes */
int pc_telemetry(const pc_link_t *l, const pc_cycle_t *c, uint8_t *out);

#endif
