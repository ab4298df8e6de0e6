/*
 * The SQS-adaptive tracking controller (Kumar, Dasgupta & Kumar 2008) as the model of an FMU:
 * the law is sqs_cosim/controller/c_law/sqs_law.c, the one the in-process controller runs
 * (compiled into this FMU unchanged), the reference is sqs_trajectory.c, and the offline
 * design is read at instantiation from the FMU's resources (design file: versioned,
 * checksummed, and pinned to this build by CTRL_DESIGN_CHECKSUM).
 *
 * The FMI side is the plant FMU's instance layer (fmus/plant/fmi_instance.c and its two API
 * wrappers), which calls its model by the names below: this header maps them onto ctrl_*.
 *
 * One doStep(t_k, dt) is one controller period: the law reads the inputs (the vehicle state
 * measured at t_k), and the outputs (the commands to hold over the next period, the wrench,
 * the nominal point, |Theta_hat|, the saturation flags) are those of that step.
 */
#ifndef CTRL_MODEL_H
#define CTRL_MODEL_H

#include "ctrl_vars.h"
#include "sqs_law.h"

#define PLANT_MESSAGE_SIZE 256

typedef enum { PLANT_OK = 0, PLANT_FAILED = 1 } PlantStatus;

/* Everything an FMU state holds: no pointer is read from it (law's pointers are set from the
 * design before every step), so a snapshot serializes by copying. */
typedef struct {
    /* Inputs: eta = (x, y, z, phi, theta, psi), nu = (u, v, w, p, q, r). */
    double eta[6], nu[6];
    /* Parameters. */
    double adaptation_gain[SQS_N_THETA];   /* diag(Gamma), tunable */
    double restoring_gain;                 /* Gamma_B, tunable */
    double disturbance_gain;               /* k_d: Gamma_d = k_d diag(M0)^2, tunable */
    int adaptation_on;                     /* 0: the estimates are held (Gamma = 0), tunable */
    int regressor_on_reference;            /* Y on the reference (desired compensation) */
    /* Outputs of the last step. */
    double commands[SQS_N_SLOTS];
    double tau_body[6];
    double eta_ref[6];
    double theta_hat_norm, restoring_hat;
    int nominal_point, n_saturated, n_at_bound, saturated;
    /* The law: its constants (the design's, then the parameters') and its state. */
    SqsLaw law;
    SqsLawState state;
    double start_time;
    long long n_steps;                     /* steps taken: time is counted, not summed (ctrl_time) */
    long long period_us;                   /* dt in whole microseconds, 0 when it is not one */
    char message[PLANT_MESSAGE_SIZE];
} CtrlModel;

/* The model interface of the instance layer, by its names. */
typedef CtrlModel PlantModel;
#define plant_set_defaults ctrl_set_defaults
#define plant_initialize ctrl_initialize
#define plant_advance ctrl_advance
#define plant_time ctrl_time
#define plant_real_slot ctrl_real_slot
#define plant_boolean_slot ctrl_boolean_slot
#define plant_get_integer ctrl_get_integer
#define plant_var_name ctrl_var_name

void ctrl_set_defaults(CtrlModel *m);
PlantStatus ctrl_initialize(CtrlModel *m, double start_time);
PlantStatus ctrl_advance(CtrlModel *m, double step_size);
double ctrl_time(const CtrlModel *m);
double *ctrl_real_slot(CtrlModel *m, unsigned int vr);
int *ctrl_boolean_slot(CtrlModel *m, unsigned int vr);
PlantStatus ctrl_get_integer(const CtrlModel *m, unsigned int vr, int *value);
const char *ctrl_var_name(unsigned int vr);

/* The design file read at instantiation (fmi2_plant.c / fmi3_plant.c call it): FI_OK (0), or
 * an Error logged through the instance naming what is wrong with the resource. */
struct FiInstance;
int ctrl_load_design(struct FiInstance *c, const char *function, const char *resource_location);
#define FI_MODEL_RESOURCES ctrl_load_design

#endif /* CTRL_MODEL_H */
