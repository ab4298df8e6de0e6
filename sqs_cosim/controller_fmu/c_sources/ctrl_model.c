/* The controller FMU's model (see ctrl_model.h). */
#include "ctrl_model.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi_instance.h"
#include "sqs_trajectory.h"

/* ------------------------------------------------------------------ the design file */

/* The design of the export, shared by every instance of this binary: the file is pinned to
 * the build by its checksum, so every instance that loads it loads the same bytes; the first
 * installs its copy (never freed: the process keeps it while the library is loaded). */
typedef struct {
    SqsLaw law;             /* the design's constants; its pointers point into `arrays` */
    SqsTrajectory trajectory;
    double *arrays;
} CtrlDesign;

static CtrlDesign *installed_design = NULL;

#define HEADER_SIZE 32
#define NAME_SIZE 32
#define MAX_FILE_SIZE (512u * 1024u * 1024u)

/* FNV-1a, 64 bits, over the payload (the plant's snapshot checksum, here of a file). */
static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t hash = 14695981039346656037ull;
    for (size_t i = 0; i < n; i++) {
        hash ^= p[i];
        hash *= 1099511628211ull;
    }
    return hash;
}

static uint32_t u32_at(const unsigned char *p) { uint32_t v; memcpy(&v, p, 4); return v; }
static uint64_t u64_at(const unsigned char *p) { uint64_t v; memcpy(&v, p, 8); return v; }

typedef struct {
    const unsigned char *payload;
    size_t size;
    char *why;              /* the first problem, for the log */
    size_t why_size;
} Sections;

/* The values of section `name` (exactly `count` of them, or at least `count` when count_min)
 * copied into `out`; 0 and why on failure. */
static int take(Sections *s, const char *name, double *out, size_t count)
{
    size_t at = 0;
    while (at + NAME_SIZE + 8 <= s->size) {
        const unsigned char *p = s->payload + at;
        uint64_t n = u64_at(p + NAME_SIZE);
        if (n > (s->size - at - NAME_SIZE - 8) / 8) break;
        if (strncmp((const char *)p, name, NAME_SIZE) == 0) {
            if (n != count) {
                snprintf(s->why, s->why_size, "section %s has %llu values, expected %llu", name,
                         (unsigned long long)n, (unsigned long long)count);
                return 0;
            }
            memcpy(out, p + NAME_SIZE + 8, 8 * count);
            return 1;
        }
        at += NAME_SIZE + 8 + 8 * (size_t)n;
    }
    snprintf(s->why, s->why_size, "no section %s", name);
    return 0;
}

static int take_ints(Sections *s, const char *name, int *out, size_t count, int lo, int hi)
{
    double v[SQS_N_SLOTS];
    if (count > SQS_N_SLOTS || !take(s, name, v, count)) return 0;
    for (size_t i = 0; i < count; i++) {
        if (!(v[i] >= lo && v[i] <= hi) || v[i] != floor(v[i])) {
            snprintf(s->why, s->why_size, "section %s: %g is not an integer in [%d, %d]", name, v[i], lo, hi);
            return 0;
        }
        out[i] = (int)v[i];
    }
    return 1;
}

/* Every field of SqsLaw by its name in fast.py's mirror ("SqsLaw.<field>"). */
static int read_law(Sections *s, SqsLaw *law, double **arrays)
{
#define INT(f, lo, hi) take_ints(s, "SqsLaw." #f, &law->f, 1, lo, hi)
#define DBL(f) take(s, "SqsLaw." #f, &law->f, 1)
#define ARR(f) take(s, "SqsLaw." #f, law->f, sizeof law->f / sizeof law->f[0])
    if (!(INT(n_points, 1, 1000000) && INT(n_installed, 0, SQS_N_SLOTS)
          && take_ints(s, "SqsLaw.slots", law->slots, SQS_N_SLOTS, 0, SQS_N_SLOTS - 1)
          && INT(measured_acceleration, 0, 1) && INT(projects, 0, 1) && INT(freeze_on_saturation, 0, 1)
          && INT(n_estimates, SQS_N_THETA, SQS_N_EST) && INT(restoring, 0, 1) && INT(desired_compensation, 0, 1)
          && DBL(t0_s) && DBL(spacing_s) && DBL(interval_tolerance) && DBL(sin_pitch_margin) && DBL(half_gamma)
          && DBL(dt_s) && DBL(normalization) && DBL(e_modification) && DBL(omega_max_rad_s) && DBL(c_th_n_s2)
          && DBL(max_thrust_n) && ARR(r_b) && ARR(mass) && ARR(mass_inv) && ARR(alloc) && ARR(gain)
          && ARR(leak_weight) && ARR(lower) && ARR(upper) && ARR(pe_scale) && ARR(w_inv)))
        return 0;
#undef INT
#undef DBL
#undef ARR
    if (!(law->dt_s > 0.0) || !(law->spacing_s > 0.0)) {
        snprintf(s->why, s->why_size, "the controller period and the nominal points' spacing must be positive");
        return 0;
    }
    size_t n = (size_t)law->n_points, sizes[4] = {12 * n, 6 * n, 6 * n, 72 * n};
    double *a = (double *)malloc(8 * (sizes[0] + sizes[1] + sizes[2] + sizes[3]));
    if (!a) {
        snprintf(s->why, s->why_size, "out of memory");
        return 0;
    }
    law->xi_r = a;
    law->eta_ddot_r = a + sizes[0];
    law->tau_r = a + sizes[0] + sizes[1];
    law->a2 = a + sizes[0] + sizes[1] + sizes[2];
    if (!(take(s, "SqsLaw.xi_r", a, sizes[0]) && take(s, "SqsLaw.eta_ddot_r", a + sizes[0], sizes[1])
          && take(s, "SqsLaw.tau_r", a + sizes[0] + sizes[1], sizes[2])
          && take(s, "SqsLaw.a2", a + sizes[0] + sizes[1] + sizes[2], sizes[3]))) {
        free(a);
        return 0;
    }
    *arrays = a;
    return 1;
}

static int read_trajectory(Sections *s, SqsTrajectory *tr, double **legs)
{
    double gl[2 * SQS_GL_N];
    if (!take(s, "trajectory", tr->head, SQS_TR_SIZE) || !take(s, "trajectory.gl", gl, 2 * SQS_GL_N)) return 0;
    memcpy(tr->gl_nodes, gl, sizeof tr->gl_nodes);
    memcpy(tr->gl_weights, gl + SQS_GL_N, sizeof tr->gl_weights);
    double kind = tr->head[SQS_TR_KIND], n = tr->head[SQS_TR_N_LEGS];
    if (!(kind == SQS_TRAJ_HELIX || kind == SQS_TRAJ_LAWNMOWER) || !(n >= 1.0 && n <= 1e6) || n != floor(n)) {
        snprintf(s->why, s->why_size, "the trajectory's kind or number of legs is not one of this build's");
        return 0;
    }
    tr->n_legs = (int)n;
    *legs = (double *)malloc(8 * SQS_LEG_SIZE * (size_t)tr->n_legs);
    if (!*legs) {
        snprintf(s->why, s->why_size, "out of memory");
        return 0;
    }
    if (!take(s, "trajectory.legs", *legs, SQS_LEG_SIZE * (size_t)tr->n_legs)) {
        free(*legs);
        return 0;
    }
    tr->legs = *legs;
    return 1;
}

/* The file's bytes: header (magic, version, sections, payload size, checksum), then the
 * sections (a 32-byte name, a count, the float64 values). 0 and why on failure. */
static CtrlDesign *parse_design(const unsigned char *bytes, size_t size, char *why, size_t why_size)
{
    if (size < HEADER_SIZE || memcmp(bytes, CTRL_DESIGN_MAGIC, 8) != 0) {
        snprintf(why, why_size, "not a design file (no %s header)", CTRL_DESIGN_MAGIC);
        return NULL;
    }
    if (u32_at(bytes + 8) != CTRL_DESIGN_VERSION) {
        snprintf(why, why_size, "format version %u, this build reads %u", u32_at(bytes + 8), CTRL_DESIGN_VERSION);
        return NULL;
    }
    if (u64_at(bytes + 16) != size - HEADER_SIZE) {
        snprintf(why, why_size, "truncated or extended: %llu bytes of sections, the header says %llu",
                 (unsigned long long)(size - HEADER_SIZE), (unsigned long long)u64_at(bytes + 16));
        return NULL;
    }
    uint64_t sum = fnv1a(bytes + HEADER_SIZE, size - HEADER_SIZE);
    if (sum != u64_at(bytes + 24)) {
        snprintf(why, why_size, "damaged: checksum %016llx, the header says %016llx", (unsigned long long)sum,
                 (unsigned long long)u64_at(bytes + 24));
        return NULL;
    }
    if (sum != CTRL_DESIGN_CHECKSUM) {
        snprintf(why, why_size, "the design of another export (checksum %016llx, this binary's is %016llx)",
                 (unsigned long long)sum, (unsigned long long)CTRL_DESIGN_CHECKSUM);
        return NULL;
    }
    CtrlDesign *d = (CtrlDesign *)calloc(1, sizeof *d);
    double *legs = NULL;
    Sections s = {bytes + HEADER_SIZE, size - HEADER_SIZE, why, why_size};
    if (!d) {
        snprintf(why, why_size, "out of memory");
        return NULL;
    }
    if (!read_law(&s, &d->law, &d->arrays)) {
        free(d);
        return NULL;
    }
    if (!read_trajectory(&s, &d->trajectory, &legs)) {
        free(d->arrays);
        free(d);
        return NULL;
    }
    return d;
}

/* The resource folder as a path: FMI 3 gives one, FMI 2 a file: URI (percent-decoded here). */
static void resource_path(const char *location, char *path, size_t size)
{
    const char *p = location;
    size_t j = 0;
    if (strncmp(p, "file:", 5) == 0) {
        p += 5;
        if (strncmp(p, "//localhost/", 12) == 0) p += 11;
        else if (strncmp(p, "///", 3) == 0) p += 2;
    }
    for (; *p && j + 1 < size; p++) {
        unsigned int code;
        if (p[0] == '%' && p[1] && p[2] && sscanf(p + 1, "%2x", &code) == 1) {
            path[j++] = (char)code;
            p += 2;
        } else {
            path[j++] = *p;
        }
    }
    path[j] = '\0';
}

int ctrl_load_design(struct FiInstance *c, const char *function, const char *resource_location)
{
    char dir[4096], path[4200], why[256] = "";
    unsigned char *bytes = NULL;
    long size = -1;
    FILE *file;
    if (!resource_location) {
        fi_log(c, FI_ERROR, "%s: no resource location: the design file %s cannot be read", function, CTRL_DESIGN_FILE);
        return FI_ERROR;
    }
    resource_path(resource_location, dir, sizeof dir);
    snprintf(path, sizeof path, "%s%s%s", dir, dir[0] && dir[strlen(dir) - 1] == '/' ? "" : "/", CTRL_DESIGN_FILE);
    file = fopen(path, "rb");
    if (file) {
        if (fseek(file, 0, SEEK_END) == 0) size = ftell(file);
        if (size >= 0 && (unsigned long)size <= MAX_FILE_SIZE && fseek(file, 0, SEEK_SET) == 0) {
            bytes = (unsigned char *)malloc(size > 0 ? (size_t)size : 1);
            if (bytes && fread(bytes, 1, (size_t)size, file) != (size_t)size) {
                free(bytes);
                bytes = NULL;
            }
        }
        fclose(file);
    }
    if (!bytes) {
        fi_log(c, FI_ERROR, "%s: cannot read the design file %s (re-export the FMU: sqs-cosim export controller)",
               function, path);
        return FI_ERROR;
    }
    CtrlDesign *d = parse_design(bytes, (size_t)size, why, sizeof why);
    free(bytes);
    if (!d) {
        fi_log(c, FI_ERROR, "%s: the design file %s is refused: %s (re-export the FMU: sqs-cosim export controller)",
               function, path, why);
        return FI_ERROR;
    }
    CtrlDesign *expected = NULL;
    if (!__atomic_compare_exchange_n(&installed_design, &expected, d, 0, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE)) {
        free(d->arrays);  /* the same bytes (pinned checksum) are already installed */
        free((void *)d->trajectory.legs);
        free(d);
    }
    return FI_OK;
}

static const CtrlDesign *design(void) { return __atomic_load_n(&installed_design, __ATOMIC_ACQUIRE); }

/* ------------------------------------------------------------------ variables */

const char *ctrl_var_name(unsigned int vr) { return vr <= PLANT_VR_MAX ? PLANT_VARS[vr].name : "?"; }

void ctrl_set_defaults(CtrlModel *m)
{
    memset(m, 0, sizeof *m);
    for (unsigned int vr = 1; vr <= PLANT_VR_MAX; vr++) {
        const PlantVarInfo *v = &PLANT_VARS[vr];
        if (v->causality == PLANT_OUTPUT) continue;
        if (v->type == PLANT_BOOLEAN) *ctrl_boolean_slot(m, vr) = v->start != 0.0;
        else *ctrl_real_slot(m, vr) = v->start;
    }
}

double *ctrl_real_slot(CtrlModel *m, unsigned int vr)
{
    if (vr >= VR_x && vr <= VR_psi) return &m->eta[vr - VR_x];
    if (vr >= VR_u && vr <= VR_r) return &m->nu[vr - VR_u];
    if (vr >= VR_adaptation_gain_1 && vr <= VR_adaptation_gain_18) return &m->adaptation_gain[vr - VR_adaptation_gain_1];
    if (vr == VR_restoring_gain) return &m->restoring_gain;
    if (vr == VR_disturbance_gain) return &m->disturbance_gain;
    if (vr >= VR_thruster_cmd_1 && vr <= VR_thruster_cmd_8) return &m->commands[vr - VR_thruster_cmd_1];
    if (vr >= VR_tau_X && vr <= VR_tau_N) return &m->tau_body[vr - VR_tau_X];
    if (vr >= VR_x_ref && vr <= VR_psi_ref) return &m->eta_ref[vr - VR_x_ref];
    if (vr == VR_theta_hat_norm) return &m->theta_hat_norm;
    if (vr == VR_restoring_hat) return &m->restoring_hat;
    return NULL;
}

int *ctrl_boolean_slot(CtrlModel *m, unsigned int vr)
{
    if (vr == VR_adaptation_on) return &m->adaptation_on;
    if (vr == VR_regressor_on_reference) return &m->regressor_on_reference;
    if (vr == VR_saturated) return &m->saturated;
    return NULL;
}

PlantStatus ctrl_get_integer(const CtrlModel *m, unsigned int vr, int *value)
{
    if (vr == VR_nominal_point) *value = m->nominal_point;
    else if (vr == VR_n_saturated) *value = m->n_saturated;
    else if (vr == VR_n_at_bound) *value = m->n_at_bound;
    else return PLANT_FAILED;
    return PLANT_OK;
}

/* ------------------------------------------------------------------ life cycle */

static PlantStatus failed(CtrlModel *m, const char *format, const char *name, double value)
{
    snprintf(m->message, sizeof m->message, format, name, value);
    return PLANT_FAILED;
}

/* The gains a step uses: the parameters', laid out in the law's slots (fast.py's _slots):
 * diag(Gamma), Gamma_B when the design estimates delta_B, Gamma_d = k_d diag(M0)^2 when it
 * estimates the disturbance; all zero with adaptation off (the estimates are then held). */
static PlantStatus set_gains(CtrlModel *m)
{
    SqsLaw *law = &m->law;
    for (int k = 0; k < SQS_N_THETA; k++)
        if (!(m->adaptation_gain[k] >= 0.0 && m->adaptation_gain[k] <= CTRL_MAX_GAIN))
            return failed(m, "parameter %s = %g must be in [0, 1e12]", PLANT_VARS[VR_adaptation_gain_1 + k].name,
                          m->adaptation_gain[k]);
    if (!(m->restoring_gain >= 0.0 && m->restoring_gain <= CTRL_MAX_GAIN))
        return failed(m, "parameter %s = %g must be in [0, 1e12]", "restoring_gain", m->restoring_gain);
    if (!(m->disturbance_gain >= 0.0 && m->disturbance_gain <= CTRL_MAX_GAIN))
        return failed(m, "parameter %s = %g must be in [0, 1e12]", "disturbance_gain", m->disturbance_gain);
    for (int k = 0; k < SQS_N_EST; k++) law->gain[k] = 0.0;
    if (!m->adaptation_on) return PLANT_OK;
    for (int k = 0; k < SQS_N_THETA; k++) law->gain[k] = m->adaptation_gain[k];
    if (law->restoring) law->gain[SQS_I_RESTORING] = m->restoring_gain;
    if (law->n_estimates == SQS_N_EST)
        for (int k = 0; k < SQS_N_DISTURBANCE; k++) {
            double mk = law->mass[7 * k];
            law->gain[SQS_I_DISTURBANCE + k] = m->disturbance_gain * (mk * mk);
        }
    return PLANT_OK;
}

/* The design's constants (pointers included), then what the parameters set. */
static PlantStatus load_law(CtrlModel *m)
{
    const CtrlDesign *d = design();
    if (!d) {
        snprintf(m->message, sizeof m->message, "no design loaded (instantiation read none)");
        return PLANT_FAILED;
    }
    m->law = d->law;
    m->law.desired_compensation = m->regressor_on_reference != 0;
    return set_gains(m);
}

PlantStatus ctrl_initialize(CtrlModel *m, double start_time)
{
    if (load_law(m)) return PLANT_FAILED;
    if (m->regressor_on_reference && m->law.measured_acceleration) {
        snprintf(m->message, sizeof m->message, "parameter regressor_on_reference = true evaluates the regressor on "
                 "the reference, its acceleration included; this design was exported with acceleration_source = "
                 "\"measured\": export it again without");
        return PLANT_FAILED;
    }
    memset(&m->state, 0, sizeof m->state);  /* Theta_hat0 = 0 (the nominal model), no last nu */
    memset(m->commands, 0, sizeof m->commands);
    memset(m->tau_body, 0, sizeof m->tau_body);
    m->theta_hat_norm = m->restoring_hat = 0.0;
    m->nominal_point = m->n_saturated = m->n_at_bound = m->saturated = 0;
    {
        double ref[SQS_REF_SIZE];
        sqs_trajectory_evaluate(&design()->trajectory, start_time, ref);
        memcpy(m->eta_ref, ref, sizeof m->eta_ref);
    }
    m->start_time = start_time;
    m->n_steps = 0;
    double us = m->law.dt_s * 1e6;
    m->period_us = fabs(us - round(us)) <= 1e-6 * us && us < 1e15 ? (long long)round(us) : 0;
    return PLANT_OK;
}

/* t_k as the master's timebase gives it to the in-process controller (cosim/timebase.py:
 * integer microseconds, then times 1e-6), so that both evaluate the law at the same double. */
double ctrl_time(const CtrlModel *m)
{
    if (m->period_us) return m->start_time + (double)(m->n_steps * m->period_us) * 1e-6;
    return m->start_time + (double)m->n_steps * m->law.dt_s;
}

static const char *const STATE_NAMES[12] = {"x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"};

/* One controller period: the law at (t_k, eta, nu), eta_r(t_k) from the reference. */
PlantStatus ctrl_advance(CtrlModel *m, double step_size)
{
    const CtrlDesign *d = design();
    double dt = m->law.dt_s, ref[SQS_REF_SIZE], out[SQS_OUT_SIZE], t = ctrl_time(m);
    if (!(fabs(step_size - dt) <= 1e-9 * dt)) {
        snprintf(m->message, sizeof m->message, "communicationStepSize %.17g s is not the controller period %.17g s "
                 "(one doStep is one step of the law): step the FMU at its period", step_size, dt);
        return PLANT_FAILED;
    }
    /* Tunable parameters may have changed since the last step; the design pointers are this
     * process's (a restored snapshot may carry another's). */
    SqsLawState keep = m->state;
    m->law.xi_r = d->law.xi_r;
    m->law.eta_ddot_r = d->law.eta_ddot_r;
    m->law.tau_r = d->law.tau_r;
    m->law.a2 = d->law.a2;
    if (set_gains(m)) return PLANT_FAILED;
    sqs_trajectory_evaluate(&d->trajectory, t, ref);
    int status = sqs_law_step(&m->law, &m->state, t, m->eta, m->nu, ref, out);
    if (status != SQS_LAW_OK) {
        m->state = keep;
        if (status == SQS_LAW_NON_FINITE_STATE) {
            for (int i = 0; i < 12; i++) {
                double v = i < 6 ? m->eta[i] : m->nu[i - 6];
                if (!isfinite(v)) return failed(m, "input %s is %g: the state must be finite", STATE_NAMES[i], v);
            }
        }
        if (status == SQS_LAW_SINGULAR_PITCH)
            return failed(m, "input %s = %.17g rad is within 0.1 deg of +-90 deg, where 3-2-1 Euler angles are "
                          "singular", "theta", m->eta[4]);
        snprintf(m->message, sizeof m->message, "the estimates' update became non-finite at t = %.17g s", t);
        return PLANT_FAILED;
    }
    memcpy(m->commands, out + SQS_OUT_COMMANDS, sizeof m->commands);
    memcpy(m->tau_body, out + SQS_OUT_TAU_BODY, sizeof m->tau_body);
    memcpy(m->eta_ref, ref + SQS_REF_ETA, sizeof m->eta_ref);
    m->nominal_point = (int)out[SQS_OUT_INTERVAL];
    m->n_saturated = (int)out[SQS_OUT_N_SATURATED];
    m->saturated = m->n_saturated > 0;
    m->n_at_bound = (int)out[SQS_OUT_N_AT_BOUND];
    double sq = 0.0;
    for (int k = 0; k < SQS_N_THETA; k++) sq += m->state.theta_hat[k] * m->state.theta_hat[k];
    m->theta_hat_norm = sqrt(sq);  /* of the estimate after this step's update */
    m->restoring_hat = m->law.restoring ? m->state.theta_hat[SQS_I_RESTORING] : 0.0;
    m->n_steps++;
    return PLANT_OK;
}
