/* The reference trajectories of sqs_cosim/trajectory.py (the helix and the lawnmower, placed
 * by origin_ned_m / heading_rad) evaluated in C for the controller FMU: eta_r, eta_dot_r and
 * eta_ddot_r at t, with the operations of trajectory.py in its order, so that the two agree
 * bit for bit on the helix and to rounding on the lawnmower's turns (whose Gauss-Legendre sums
 * numpy evaluates with its own vector loops). Every constant that trajectory.py derives
 * (the lawnmower's legs and turn time, the placement's rotation and shift, the quadrature
 * nodes) is computed there once and handed over: nothing of the construction is repeated. */
#ifndef SQS_TRAJECTORY_H
#define SQS_TRAJECTORY_H

enum { SQS_TRAJ_HELIX = 1, SQS_TRAJ_LAWNMOWER = 2 };

/* The fixed part, in this order (controller_fmu/design_file.py writes it). */
enum {
    SQS_TR_KIND, SQS_TR_IDENTITY, SQS_TR_COS, SQS_TR_SIN, SQS_TR_DELTA, SQS_TR_SHIFT_X, SQS_TR_SHIFT_Y,
    SQS_TR_SHIFT_Z, SQS_TR_RADIUS, SQS_TR_OMEGA, SQS_TR_CLIMB, SQS_TR_PSI0, SQS_TR_SPEED, SQS_TR_LEG_LENGTH,
    SQS_TR_LEG_DURATION, SQS_TR_TURN_DURATION, SQS_TR_PERIOD, SQS_TR_N_LEGS, SQS_TR_SIZE
};
#define SQS_GL_N 40       /* Gauss-Legendre nodes on [0, 1] (trajectory._GL_NODES) */
#define SQS_LEG_SIZE 4    /* per leg: start x, start y, heading, sign of the turn after it */

typedef struct {
    double head[SQS_TR_SIZE];
    double gl_nodes[SQS_GL_N], gl_weights[SQS_GL_N];
    int n_legs;
    const double *legs;   /* n_legs x SQS_LEG_SIZE */
} SqsTrajectory;

/* ref[0..5] = eta_r, ref[6..11] = eta_dot_r, ref[12..17] = eta_ddot_r at t_s. */
void sqs_trajectory_evaluate(const SqsTrajectory *tr, double t_s, double ref[18]);

/* The same for n times (tests hold it to trajectory.py through the FMU's own binary). */
int sqs_trajectory_table(const double head[SQS_TR_SIZE], const double gl[2 * SQS_GL_N], const double *legs,
                         const double *t_s, int n, double *ref);

#endif
