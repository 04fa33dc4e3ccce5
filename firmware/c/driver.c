/* qc_driver: run the C controller over a vectors CSV (as written by `quadhil firmware vectors`)
 * and print its outputs as CSV, so that anyone can diff the C against the Python.
 *
 *   qc_driver V.csv > C.csv        (or: qc_driver < V.csv)
 *
 * Input columns are found by name (seq, step, param_id, param_value and the QC_IN_NAMES); other
 * columns, such as the Python outputs, are ignored. A new `seq` value starts from the power-on
 * state with the default tunables. A non-zero param_id is applied (qc_set_param) before that
 * row's cycle. Output: seq,step,param_result,<QC_OUT_NAMES>. Exit 2 on malformed input. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controller.h"

#define MAX_LINE 8192
#define MAX_COLS 256

static int split(char *line, char **cols)
{
    int n = 0;
    char *c = line;
    cols[n++] = c;
    for (; *c; c++) {
        if (*c == ',') {
            *c = '\0';
            if (n == MAX_COLS)
                return -1;
            cols[n++] = c + 1;
        } else if (*c == '\n' || *c == '\r') {
            *c = '\0';
            break;
        }
    }
    return n;
}

static int find(char **cols, int n, const char *name)
{
    int k;
    for (k = 0; k < n; k++)
        if (strcmp(cols[k], name) == 0)
            return k;
    return -1;
}

static int parse_i64(const char *text, long long *v)
{
    char *end;
    errno = 0;
    *v = strtoll(text, &end, 10);
    return errno == 0 && end != text && *end == '\0';
}

int main(int argc, char **argv)
{
    static char line[MAX_LINE];
    char *cols[MAX_COLS];
    int in_col[QC_N_IN], seq_col, step_col, pid_col, pval_col, n, k, lineno = 1;
    long long seq = -1, prev_seq = -2, step = 0, v;
    int32_t in[QC_N_IN], out[QC_N_OUT];
    qc_state_t s;
    FILE *f = stdin;

    if (argc > 1 && !(f = fopen(argv[1], "r"))) {
        fprintf(stderr, "qc_driver: error: cannot open %s\n", argv[1]);
        return 2;
    }
    if (!fgets(line, sizeof line, f) || (n = split(line, cols)) < 0) {
        fprintf(stderr, "qc_driver: error: line 1: no header\n");
        return 2;
    }
    for (k = 0; k < QC_N_IN; k++) {
        in_col[k] = find(cols, n, QC_IN_NAMES[k]);
        if (in_col[k] < 0) {
            fprintf(stderr, "qc_driver: error: line 1: missing column %s\n", QC_IN_NAMES[k]);
            return 2;
        }
    }
    seq_col = find(cols, n, "seq");
    step_col = find(cols, n, "step");
    pid_col = find(cols, n, "param_id");
    pval_col = find(cols, n, "param_value");

    printf("seq,step,param_result");
    for (k = 0; k < QC_N_OUT; k++)
        printf(",%s", QC_OUT_NAMES[k]);
    printf("\n");

    qc_init(&s);
    while (fgets(line, sizeof line, f)) {
        int m, result = 0;
        lineno++;
        if (line[0] == '\n' || line[0] == '\0')
            continue;
        m = split(line, cols);
        if (m != n) {
            fprintf(stderr, "qc_driver: error: line %d: %d columns, the header has %d\n", lineno, m, n);
            return 2;
        }
        seq = 0;
        if (seq_col >= 0 && !parse_i64(cols[seq_col], &seq)) {
            fprintf(stderr, "qc_driver: error: line %d column seq: not an integer\n", lineno);
            return 2;
        }
        if (seq != prev_seq) {
            qc_init(&s);
            prev_seq = seq;
            step = 0;
        }
        if (step_col >= 0 && !parse_i64(cols[step_col], &step)) {
            fprintf(stderr, "qc_driver: error: line %d column step: not an integer\n", lineno);
            return 2;
        }
        for (k = 0; k < QC_N_IN; k++) {
            if (!parse_i64(cols[in_col[k]], &v) || v < INT32_MIN || v > INT32_MAX) {
                fprintf(stderr, "qc_driver: error: line %d column %s: not an int32\n", lineno, QC_IN_NAMES[k]);
                return 2;
            }
            in[k] = (int32_t)v;
        }
        if (pid_col >= 0 && pval_col >= 0) {
            long long id, val;
            if (!parse_i64(cols[pid_col], &id) || !parse_i64(cols[pval_col], &val) || val < INT32_MIN ||
                val > INT32_MAX || id < INT32_MIN || id > INT32_MAX) {
                fprintf(stderr, "qc_driver: error: line %d column param_id/param_value: not an int32\n", lineno);
                return 2;
            }
            if (id != 0)
                result = qc_set_param(&s, (int32_t)id, (int32_t)val);
        }
        qc_step(&s, in, out);
        printf("%lld,%lld,%d,%lu", seq, step, result, (unsigned long)(uint32_t)out[0]);
        for (k = 1; k < QC_N_OUT; k++)
            printf(",%ld", (long)out[k]);
        printf("\n");
        step++;
    }
    return 0;
}
