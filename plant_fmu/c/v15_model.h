/* Reis V15 links 1-3 with drives: the model's data and physics entry points.
 * The FMI boilerplate lives in fmi2_interface.c; equations are in README.md. */
#ifndef V15_MODEL_H
#define V15_MODEL_H

#include "model_variables.h"

#define NJ 3

enum { MODE_SLIDING = 0, MODE_STUCK = 1 };

typedef struct {
    double r[N_REAL];          /* every Real, indexed by value reference */
    int b[N_BOOL];             /* every Boolean, indexed by value reference */
    double time;
    /* discrete state */
    int mode[NJ];              /* MODE_SLIDING / MODE_STUCK per motor */
    int slide_dir[NJ];         /* +1 / -1: direction of motion while sliding */
    int brake;                 /* brakes holding */
    int overcurrent;           /* latched */
    int hanging_attached;      /* the dead weight still hangs from the tool */
    /* derived, refreshed by model_setup() */
    double R0[NJ][3][3];       /* joint placement rotations, parent -> joint frame */
    double p0[NJ][3];          /* joint placement translations */
    double T[NJ][NJ];          /* motor -> joint */
    double Tinv[NJ][NJ];
    /* scratch of the last dynamics evaluation */
    double lambda[NJ];         /* stiction torque of stuck motors */
    double i_cmd[NJ];          /* unsaturated current commands */
    int outputs_valid;
    /* the first RK4 stage of the next step, when the stiction decision has
     * already computed it at this state (cleared by any change) */
    double k1[N_STATES];
    double k1_icmd[NJ];
    int k1_valid;
} ModelData;

/* fixed-size state of the FMU, for get/set/serialize FMUstate */
typedef ModelData ModelState;

void model_defaults(ModelData *m);
int model_setup(ModelData *m, char *why, int why_len);   /* 0 ok, else reason in why */
void model_initialize(ModelData *m);
void model_get_states(const ModelData *m, double *x);
void model_set_states(ModelData *m, const double *x);
void model_derivatives(ModelData *m, double *dx);
void model_event_indicators(ModelData *m, double *z);
/* event iteration: re-decide brakes and friction modes; returns 1 if states changed */
int model_update_discrete(ModelData *m);
void model_completed_step(ModelData *m);
/* the next time event (hanging mass release); returns 0 if none */
int model_next_event_time(const ModelData *m, double *t);
/* co-simulation: advance by h with the internal fixed step */
void model_do_step(ModelData *m, double h);
void model_update_outputs(ModelData *m);

/* exported for cross-checks against an independent dynamics library:
 * joint-space mass matrix (row-major 3x3), Coriolis+gravity and gravity. */
#if defined(_WIN32)
#define V15_EXPORT __declspec(dllexport)
#else
#define V15_EXPORT __attribute__((visibility("default")))
#endif
V15_EXPORT int v15_rigid_body_terms(const double *params, const double *q, const double *qd,
                                    double *M, double *h, double *g);

#endif
