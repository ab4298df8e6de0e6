/*
 * 6-DOF AUV plant in plain C99 (no FMI types): Fossen (2011) equations as in
 * sqs_cosim/vehicle/dynamics.py and kinematics.py, integrated by fixed-step RK4.
 *
 *   M nu_dot + C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r + g(eta) = tau - M_A nu_c_dot
 *   eta_dot = J(eta) nu,   nu_r = nu - nu_c,   nu_c = [R^T v_c; 0]
 *
 * The FMI layer (fmi_instance.c, shared by the API wrappers fmi2_plant.c and fmi3_plant.c)
 * only checks and translates calls; every value lives in PlantModel and is reached through
 * plant_real_slot / plant_boolean_slot by value reference.
 */
#ifndef PLANT_MODEL_H
#define PLANT_MODEL_H

#include "plant_vars.h"

#define PLANT_N_THRUSTERS 8
#define PLANT_N_DOF 6
#define PLANT_N_STATES 12
#define PLANT_MESSAGE_SIZE 256

typedef enum { PLANT_OK = 0, PLANT_FAILED = 1 } PlantStatus;

/* Parameters, as set through the FMU (starts from the generated table). */
typedef struct {
    double mass, weight, buoyancy;
    double r_g[3], r_b[3], inertia[3];
    double added_mass[PLANT_N_DOF];          /* X_udot .. N_rdot (Fossen sign, <= 0) */
    double linear_damping[PLANT_N_DOF];      /* X_u .. N_r */
    double quadratic_damping[PLANT_N_DOF];   /* X_uu .. N_rr */
    double omega_max, c_th;
    double configuration[PLANT_N_DOF][PLANT_N_THRUSTERS];
    int installed[PLANT_N_THRUSTERS];        /* 0 or 1 */
    double internal_step;
    double state0[PLANT_N_STATES];           /* x0 .. r0 */
} PlantParams;

typedef struct {
    PlantParams p;
    /* Inputs, held constant over a communication step (zero-order hold). */
    double cmd[PLANT_N_THRUSTERS];
    double current_ned[3];
    /* Constant after plant_initialize: M_RB, M_A, M = M_RB + M_A and its Cholesky factor L
     * (M = L L^T), computed once because M does not depend on the state. */
    double M_RB[PLANT_N_DOF][PLANT_N_DOF];
    double M_A[PLANT_N_DOF][PLANT_N_DOF];
    double M[PLANT_N_DOF][PLANT_N_DOF];
    double L[PLANT_N_DOF][PLANT_N_DOF];
    /* The hot path multiplies instead of solving: M^-1 (from L, once) and M_A's diagonal. */
    double M_inv[PLANT_N_DOF][PLANT_N_DOF];
    double M_A_diag[PLANT_N_DOF];
    /* State [eta; nu] and time: plant_time() = start_time + n_steps * h + partial_s. Full RK4
     * steps are counted, not summed, so they add no t += h drift however long the run; only the
     * shorter last substeps of communication steps that are not a multiple of h are summed
     * into partial_s (+=), one rounding per such step. */
    double state[PLANT_N_STATES];
    double start_time;
    long long n_steps;
    double partial_s;
    /* Outputs computed after each step. */
    double nu_dot[PLANT_N_DOF];
    double accel[3];                         /* v_dot + omega x v, body FRD */
    double specific_force[3];                /* accel minus standard gravity, body FRD */
    double quaternion[4];                    /* w, x, y, z with w >= 0 */
    double thrust[PLANT_N_THRUSTERS];
    int clamped_steps;
    /* The last failure, naming the variable or condition. */
    char message[PLANT_MESSAGE_SIZE];
} PlantModel;

/* Parameters and inputs to their generated start values; state, time and outputs to zero. */
void plant_set_defaults(PlantModel *m);

/* Check every parameter; on failure m->message names it. */
PlantStatus plant_validate(PlantModel *m);

/* Validate, factor M, set the state to state0 at start_time and compute the outputs. */
PlantStatus plant_initialize(PlantModel *m, double start_time);

/* Advance exactly step_size seconds: floor(step/h) RK4 steps plus one shorter last substep
 * when step_size is not a multiple of h. Inputs are checked (NaN/inf) first; a substep whose
 * result is not finite fails, naming the state, and leaves the state of the substep before. */
PlantStatus plant_advance(PlantModel *m, double step_size);

double plant_time(const PlantModel *m);

/* Storage of a Real / Boolean variable by value reference, or NULL (time, wrong type,
 * unknown vr). Integer outputs are read with plant_get_integer. */
double *plant_real_slot(PlantModel *m, unsigned int vr);
int *plant_boolean_slot(PlantModel *m, unsigned int vr);
PlantStatus plant_get_integer(const PlantModel *m, unsigned int vr, int *value);

/* Name of a value reference for log messages ("?" when unknown). */
const char *plant_var_name(unsigned int vr);

#endif /* PLANT_MODEL_H */
