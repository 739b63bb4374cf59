/* The direct closed loop of station/direct_loop.py in C: the PI law and the
 * encoder model of the planner's closed-loop energy, stepping an FMI 2.0
 * Co-Simulation instance through its own fmi2 entry points.
 *
 * Same cycle convention, same arithmetic, same call sequence as the Python
 * loop (station.direct_loop.direct_closed_loop with controller.pi_law.PiLaw):
 *   read q, motor_angle, current, energy_total at t_k (one fmi2GetReal);
 *   measured q = offset + K @ (floor(motor_angle * counts_per_rad) - c0);
 *   PI law with conditional integration, round half to even, clip;
 *   servo voltages K_DAC * counts (one fmi2SetReal of every real input),
 *   servo enable on the first cycle if it was off (fmi2SetBoolean);
 *   fmi2DoStep(t_k, T).
 * Every expression is evaluated in the order the Python code evaluates it
 * (left to right, no fused multiply-add: build with -ffp-contract=off), so
 * the results agree to the last bit; tests/planner/test_evaluation_fast_path.py
 * holds them to that.
 *
 * No parameter lives here: gains, directions, encoder scale and offsets,
 * K_DAC and the value references are handed in by station/direct_loop.py,
 * which takes them from the law, the encoder model and robots.toml.
 */

#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "fmi2FunctionTypes.h"

/* the probe: q[1..3], motor_angle[1..3], current[1..3], energy_total */
#define N_PROBE 10

typedef struct {
    /* the FMU instance */
    fmi2Component component;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2DoStepTYPE *do_step;
    const fmi2ValueReference *probe_vr;  /* N_PROBE */
    const fmi2ValueReference *input_vr;  /* servo_voltage[1..3] first */
    fmi2Real *input_buf;                 /* the wrapper's input buffer */
    size_t n_inputs;
    const fmi2ValueReference *enable_vr; /* servo_enable */
    fmi2Boolean *enable_buf;
    int32_t enable_pending;              /* servos off: switch them on in cycle 0 */
    double t;                            /* in: time now; out: time reached */
    double h;                            /* controller period (s) */
    double K_DAC;                        /* V per count */
    /* the encoder model */
    int32_t quantize;
    double counts_per_rad;
    double c0[3];
    double K[3][3];
    double offset[3];
    /* the PI law */
    double kp[3];
    double ki[3];
    double d[3][3];
    double dt;                           /* 1 ("sum") or the period ("time") */
    double limit;
    double integral[3];                  /* in and out */
    int64_t last_output[3];              /* out */
    /* the failure, if any */
    int64_t failed_cycle;
    int32_t failed_call;                 /* 1 GetReal, 2 SetReal, 3 SetBoolean, 4 DoStep */
    int32_t failed_status;
} DirectLoop;

enum { CALL_GET_REAL = 1, CALL_SET_REAL, CALL_SET_BOOLEAN, CALL_DO_STEP };

static int failed(DirectLoop *p, int64_t k, int call, fmi2Status s) {
    p->failed_cycle = k;
    p->failed_call = call;
    p->failed_status = (int32_t)s;
    return 1;
}

/* PiLaw.update: servo counts (clipped) from setpoint and measured angles */
static void pi_update(DirectLoop *p, const double sp[3], const double qm[3], int64_t out[3]) {
    double e[3], t[3], u[3], c[3];
    for (int j = 0; j < 3; j++) e[j] = sp[j] - qm[j];
    for (int j = 0; j < 3; j++) t[j] = p->integral[j] + e[j] * p->dt;
    for (int j = 0; j < 3; j++) u[j] = p->kp[j] * e[j] + p->ki[j] * t[j];
    for (int i = 0; i < 3; i++)
        c[i] = nearbyint(p->d[i][0] * u[0] + p->d[i][1] * u[1] + p->d[i][2] * u[2]);
    double lim = p->limit;
    if (fabs(c[0]) > lim || fabs(c[1]) > lim || fabs(c[2]) > lim) {
        int clipped[3], hold[3], any = 0;
        for (int i = 0; i < 3; i++) clipped[i] = fabs(c[i]) > lim;
        for (int j = 0; j < 3; j++) {
            hold[j] = 0;
            if (e[j] != 0.0)
                for (int i = 0; i < 3; i++)
                    if (clipped[i] && p->d[i][j] * copysign(1.0, c[i]) * e[j] > 0.0) hold[j] = 1;
            any |= hold[j];
        }
        if (any) {
            for (int j = 0; j < 3; j++) {
                if (hold[j]) t[j] = p->integral[j];
                u[j] = p->kp[j] * e[j] + p->ki[j] * t[j];
            }
            for (int i = 0; i < 3; i++)
                c[i] = nearbyint(p->d[i][0] * u[0] + p->d[i][1] * u[1] + p->d[i][2] * u[2]);
        }
    }
    for (int j = 0; j < 3; j++) p->integral[j] = t[j];
    for (int i = 0; i < 3; i++) {
        double v = c[i] < -lim ? -lim : c[i];
        v = v > lim ? lim : v;
        out[i] = (int64_t)v;
        p->last_output[i] = out[i];
    }
}

/* n cycles over the setpoint rows sp (n x 3). Fills q_measured, q_true,
 * counts, current (n x 3) and energy (n + 1). Returns 0, or 1 with the
 * failed call recorded (the arrays are filled up to that cycle). */
int direct_loop_run(DirectLoop *p, const double *sp, int64_t n, double *q_measured,
                    double *q_true, int64_t *counts, double *current, double *energy) {
    double v[N_PROBE];
    fmi2Status s = p->get_real(p->component, p->probe_vr, N_PROBE, v);
    if (s > fmi2Warning) return failed(p, 0, CALL_GET_REAL, s);
    for (int64_t k = 0; k < n; k++) {
        double *qm = q_measured + 3 * k;
        for (int j = 0; j < 3; j++) {
            q_true[3 * k + j] = v[j];
            current[3 * k + j] = v[6 + j];
        }
        energy[k] = v[9];
        if (p->quantize) {
            double c[3];
            for (int m = 0; m < 3; m++) c[m] = floor(v[3 + m] * p->counts_per_rad) - p->c0[m];
            for (int j = 0; j < 3; j++)
                qm[j] = p->offset[j] + p->K[j][0] * c[0] + p->K[j][1] * c[1] + p->K[j][2] * c[2];
        } else {
            for (int j = 0; j < 3; j++) qm[j] = v[j];
        }
        int64_t *out = counts + 3 * k;
        pi_update(p, sp + 3 * k, qm, out);
        for (int i = 0; i < 3; i++) p->input_buf[i] = p->K_DAC * (double)out[i];
        s = p->set_real(p->component, p->input_vr, p->n_inputs, p->input_buf);
        if (s > fmi2Warning) return failed(p, k, CALL_SET_REAL, s);
        if (p->enable_pending) {
            p->enable_buf[0] = fmi2True;
            s = p->set_boolean(p->component, p->enable_vr, 1, p->enable_buf);
            if (s > fmi2Warning) return failed(p, k, CALL_SET_BOOLEAN, s);
            p->enable_pending = 0;
        }
        s = p->do_step(p->component, p->t, p->h, fmi2True);
        if (s > fmi2Warning) return failed(p, k, CALL_DO_STEP, s);
        p->t += p->h;
        s = p->get_real(p->component, p->probe_vr, N_PROBE, v);
        if (s > fmi2Warning) return failed(p, k + 1, CALL_GET_REAL, s);
    }
    energy[n] = v[9];
    return 0;
}
