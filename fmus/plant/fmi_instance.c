/*
 * The FMI instance layer shared by fmi2_plant.c and fmi3_plant.c (see fmi_instance.h).
 * Every function takes the instance first and refuses a NULL one with FI_ERROR (nothing can
 * be logged without an instance); every array and output pointer is checked before use.
 */
#include "fmi_instance.h"

#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>

static const char *const CATEGORY_NAMES[FI_N_CATEGORIES] = {
    "logEvents", "logStatusWarning", "logStatusError", "logAll",
};

static const char *mode_name(const FiInstance *c, FiMode mode)
{
    static const char *const names[FI_N_MODES] = {
        "Instantiated", "InitializationMode", NULL, "Terminated", "Error",
    };
    if (mode == FI_MODE_STEPPING) return c->api->step_mode_name;
    return (unsigned int)mode < FI_N_MODES ? names[mode] : "?";
}

/* ------------------------------------------------------------------ logging and checks */

void fi_log(FiInstance *c, FiStatus status, const char *format, ...)
{
    char text[2 * PLANT_MESSAGE_SIZE];
    int category = status == FI_OK ? FI_CAT_EVENTS : status == FI_WARNING ? FI_CAT_WARNING : FI_CAT_ERROR;
    va_list args;
    if (!c->category_on[category] && !c->category_on[FI_CAT_ALL]) return;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    c->api->log(c, status, CATEGORY_NAMES[category], text);
}

static void set_all_categories(FiInstance *c, int on)
{
    int k;
    for (k = 0; k < FI_N_CATEGORIES; k++) c->category_on[k] = on;
}

/* Errors are logged unless switched off with SetDebugLogging; the rest only when on. */
FiStatus fi_set_debug_logging(FiInstance *c, const char *function, int on, size_t n, const char *const categories[])
{
    size_t i;
    int k;
    if (!c) return FI_ERROR;
    if (n == 0) {
        set_all_categories(c, on);
        return FI_OK;
    }
    if (!fi_not_null(c, function, "categories", categories)) return FI_ERROR;
    for (i = 0; i < n; i++) {
        for (k = 0; k < FI_N_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], CATEGORY_NAMES[k]) == 0) break;
        if (k == FI_N_CATEGORIES) {
            fi_log(c, FI_ERROR, "%s: unknown log category '%s'", function, categories[i] ? categories[i] : "(null)");
            return FI_ERROR;
        }
        if (k == FI_CAT_ALL) set_all_categories(c, on);
        else c->category_on[k] = on;
    }
    return FI_OK;
}

int fi_allowed(FiInstance *c, const char *function, unsigned int modes)
{
    if (!c) return 0;
    if (modes & (1u << c->s.mode)) return 1;
    fi_log(c, FI_ERROR, "%s called in state %s", function, mode_name(c, c->s.mode));
    return 0;
}

/* Also 0 for a NULL instance (which cannot log), so that a caller may then use c. */
int fi_not_null(FiInstance *c, const char *function, const char *argument, const void *pointer)
{
    if (!c) return 0;
    if (pointer) return 1;
    fi_log(c, FI_ERROR, "%s: argument %s is NULL", function, argument);
    return 0;
}

FiStatus fi_unsupported(FiInstance *c, const char *function, const char *why)
{
    if (c) fi_log(c, FI_ERROR, "%s is not supported (%s)", function, why);
    return FI_ERROR;
}

static FiStatus model_failed(FiInstance *c, const char *function)
{
    fi_log(c, FI_ERROR, "%s: %s", function, c->s.model.message);
    c->s.mode = FI_MODE_ERROR;
    return FI_ERROR;
}

/* ------------------------------------------------------------------ instance */

int fi_token_matches(const char *token, const char *function, const char *what, char *text, size_t size)
{
    if (token && strcmp(token, PLANT_GUID) == 0) return 1;
    snprintf(text, size, "%s: %s mismatch: this binary is %s, the caller passed %.80s "
             "(modelDescription.xml and binary from different builds?)",
             function, what, PLANT_GUID, token ? token : "(null)");
    return 0;
}

FiStatus fi_init(FiInstance *c, const FiApi *api, const char *function, const char *name, int logging_on)
{
    size_t n = strlen(name) + 1;
    memset(&c->s, 0, sizeof c->s);
    c->api = api;
    c->name = (char *)api->allocate(c, n);
    if (!c->name) return FI_ERROR;
    memcpy(c->name, name, n);
    set_all_categories(c, logging_on);
    c->category_on[FI_CAT_ERROR] = 1; /* errors explain an Error status; off only via SetDebugLogging */
    c->s.magic = FI_SNAPSHOT_MAGIC;
    c->s.size = (uint32_t)sizeof c->s;
    strncpy(c->s.guid, PLANT_GUID, sizeof c->s.guid - 1);
    plant_set_defaults(&c->s.model);
    c->s.mode = FI_MODE_INSTANTIATED;
    fi_log(c, FI_OK, "%s: instance '%s' created", function, name);
    return FI_OK;
}

void fi_free_instance(FiInstance *c)
{
    const FiApi *api;
    if (!c) return;
    api = c->api;
    api->release(c, c->name);
    c->s.magic = 0;
    api->release(c, c);
}

/* ------------------------------------------------------------------ life cycle */

FiStatus fi_setup_experiment(FiInstance *c, const char *function, double start_time)
{
    if (!fi_allowed(c, function, FI_INST)) return FI_ERROR;
    if (!isfinite(start_time)) {
        fi_log(c, FI_ERROR, "%s: startTime must be finite", function);
        return FI_ERROR;
    }
    c->s.model.start_time = start_time;
    return FI_OK;
}

FiStatus fi_enter_initialization(FiInstance *c, const char *function)
{
    if (!fi_allowed(c, function, FI_INST)) return FI_ERROR;
    c->s.mode = FI_MODE_INITIALIZATION;
    fi_log(c, FI_OK, "%s at t = %g", function, c->s.model.start_time);
    return FI_OK;
}

FiStatus fi_exit_initialization(FiInstance *c, const char *function)
{
    if (!fi_allowed(c, function, FI_INIT)) return FI_ERROR;
    if (plant_initialize(&c->s.model, c->s.model.start_time)) return model_failed(c, function);
    c->s.mode = FI_MODE_STEPPING; /* no event mode: straight to stepping */
    fi_log(c, FI_OK, "%s: t = %g", function, plant_time(&c->s.model));
    return FI_OK;
}

FiStatus fi_terminate(FiInstance *c, const char *function)
{
    if (!fi_allowed(c, function, FI_STEP)) return FI_ERROR;
    c->s.mode = FI_MODE_TERMINATED;
    fi_log(c, FI_OK, "%s at t = %g", function, plant_time(&c->s.model));
    return FI_OK;
}

FiStatus fi_reset(FiInstance *c, const char *function)
{
    if (!fi_allowed(c, function, FI_ANY)) return FI_ERROR;
    plant_set_defaults(&c->s.model);
    c->s.mode = FI_MODE_INSTANTIATED;
    fi_log(c, FI_OK, "%s", function);
    return FI_OK;
}

/* ------------------------------------------------------------------ get and set */

/* The arrays of a get/set: present when non-empty, one value per value reference. */
static int arrays_ok(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                     const void *values, size_t n_values)
{
    if (nvr != n_values) {
        fi_log(c, FI_ERROR, "%s: %u value references but %u values (all variables are scalars)",
               function, (unsigned int)nvr, (unsigned int)n_values);
        return 0;
    }
    if (nvr == 0) return 1;
    return fi_not_null(c, function, c->api->vr_argument, vr)
        && fi_not_null(c, function, c->api->values_argument, values);
}

static int known_vr(FiInstance *c, const char *function, unsigned int vr)
{
    if (vr <= PLANT_VR_MAX) return 1;
    fi_log(c, FI_ERROR, "%s: unknown value reference %u", function, vr);
    return 0;
}

static FiStatus wrong_type(FiInstance *c, const char *function, unsigned int vr, const char *type)
{
    fi_log(c, FI_ERROR, "%s: %s is not %s %s variable", function, plant_var_name(vr),
           strchr("AEIOU", type[0]) ? "an" : "a", type);
    return FI_ERROR;
}

/* In initialization mode the outputs are those of the initial state and current parameters. */
static FiStatus refresh_initial_outputs(FiInstance *c, const char *function)
{
    PlantModel trial;
    if (c->s.mode != FI_MODE_INITIALIZATION) return FI_OK;
    memcpy(&trial, &c->s.model, sizeof trial);
    if (plant_initialize(&trial, trial.start_time)) {
        fi_log(c, FI_ERROR, "%s: %s", function, trial.message);
        return FI_ERROR;
    }
    memcpy(&c->s.model, &trial, sizeof trial);
    return FI_OK;
}

static int get_ready(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                     const void *values, size_t n_values, int refresh)
{
    if (!fi_allowed(c, function, FI_GET) || !arrays_ok(c, function, vr, nvr, values, n_values)) return 0;
    return !(refresh && nvr > 0 && refresh_initial_outputs(c, function));
}

FiStatus fi_get_real(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                     double values[], size_t n_values)
{
    size_t i;
    if (!get_ready(c, function, vr, nvr, values, n_values, 1)) return FI_ERROR;
    for (i = 0; i < nvr; i++) {
        double *slot;
        if (!known_vr(c, function, vr[i])) return FI_ERROR;
        if (vr[i] == VR_time) {
            values[i] = plant_time(&c->s.model);
            continue;
        }
        slot = plant_real_slot(&c->s.model, vr[i]);
        if (!slot) return wrong_type(c, function, vr[i], c->api->real_type);
        values[i] = *slot;
    }
    return FI_OK;
}

FiStatus fi_get_integer(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                        int values[], size_t n_values)
{
    size_t i;
    if (!get_ready(c, function, vr, nvr, values, n_values, 1)) return FI_ERROR;
    for (i = 0; i < nvr; i++) {
        if (!known_vr(c, function, vr[i])) return FI_ERROR;
        if (plant_get_integer(&c->s.model, vr[i], &values[i])) return wrong_type(c, function, vr[i], c->api->integer_type);
    }
    return FI_OK;
}

FiStatus fi_get_boolean(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                        void *values, size_t n_values)
{
    size_t i;
    if (!get_ready(c, function, vr, nvr, values, n_values, 0)) return FI_ERROR;
    for (i = 0; i < nvr; i++) {
        int *slot;
        if (!known_vr(c, function, vr[i])) return FI_ERROR;
        slot = plant_boolean_slot(&c->s.model, vr[i]);
        if (!slot) return wrong_type(c, function, vr[i], "Boolean");
        if (c->api->c99_boolean) ((bool *)values)[i] = *slot != 0;
        else ((int *)values)[i] = *slot != 0;
    }
    return FI_OK;
}

/* Parameters are fixed: settable only before ExitInitializationMode; inputs always. */
static int settable(FiInstance *c, const char *function, unsigned int vr)
{
    PlantCausality causality;
    if (!known_vr(c, function, vr)) return 0;
    causality = PLANT_VARS[vr].causality;
    if (causality == PLANT_INPUT) return 1;
    if (causality == PLANT_PARAMETER) {
        if (c->s.mode == FI_MODE_INSTANTIATED || c->s.mode == FI_MODE_INITIALIZATION) return 1;
        if (PLANT_VARS[vr].tunable && c->s.mode == FI_MODE_STEPPING) return 1; /* read at each step */
        fi_log(c, FI_ERROR, "%s: parameter %s is fixed; set it before %s (called in state %s)", function,
               PLANT_VARS[vr].name, c->api->exit_initialization, mode_name(c, c->s.mode));
        return 0;
    }
    fi_log(c, FI_ERROR, "%s: %s is an %s and cannot be set", function, PLANT_VARS[vr].name,
           causality == PLANT_OUTPUT ? "output" : "independent variable");
    return 0;
}

static int set_ready(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                     const void *values, size_t n_values)
{
    return fi_allowed(c, function, FI_SET) && arrays_ok(c, function, vr, nvr, values, n_values);
}

FiStatus fi_set_real(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                     const double values[], size_t n_values)
{
    size_t i;
    if (!set_ready(c, function, vr, nvr, values, n_values)) return FI_ERROR;
    for (i = 0; i < nvr; i++) {
        double *slot;
        if (!settable(c, function, vr[i])) return FI_ERROR;
        slot = plant_real_slot(&c->s.model, vr[i]);
        if (!slot) return wrong_type(c, function, vr[i], c->api->real_type);
        *slot = values[i];
    }
    return FI_OK;
}

/* The only Integer variable is an output: any non-empty call fails. */
FiStatus fi_set_integer(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                        const int values[], size_t n_values)
{
    if (!set_ready(c, function, vr, nvr, values, n_values)) return FI_ERROR;
    if (nvr == 0) return FI_OK;
    if (!settable(c, function, vr[0])) return FI_ERROR;
    return wrong_type(c, function, vr[0], c->api->integer_type);
}

FiStatus fi_set_boolean(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                        const void *values, size_t n_values)
{
    size_t i;
    if (!set_ready(c, function, vr, nvr, values, n_values)) return FI_ERROR;
    for (i = 0; i < nvr; i++) {
        int *slot;
        if (!settable(c, function, vr[i])) return FI_ERROR;
        slot = plant_boolean_slot(&c->s.model, vr[i]);
        if (!slot) return wrong_type(c, function, vr[i], "Boolean");
        *slot = c->api->c99_boolean ? ((const bool *)values)[i] : ((const int *)values)[i] != 0;
    }
    return FI_OK;
}

FiStatus fi_no_variables(FiInstance *c, const char *function, unsigned int modes, const char *type,
                         const unsigned int vr[], size_t nvr, const void *values)
{
    if (!fi_allowed(c, function, modes)) return FI_ERROR;
    if (nvr == 0) return FI_OK;
    if (!fi_not_null(c, function, c->api->vr_argument, vr)
        || !fi_not_null(c, function, c->api->values_argument, values)) return FI_ERROR;
    fi_log(c, FI_ERROR, "%s: the FMU has no %s variables", function, type);
    return FI_ERROR;
}

/* ------------------------------------------------------------------ FMU state */

/* 0 when `s` is a snapshot of this build in a mode a state can be taken in; else 1 and why. */
static int snapshot_problem(const FiSnapshot *s, char *why, size_t n)
{
    if (s->magic != FI_SNAPSHOT_MAGIC) snprintf(why, n, "no sqs_plant state tag");
    else if (s->size != sizeof *s) snprintf(why, n, "size %u, expected %u", (unsigned int)s->size, (unsigned int)sizeof *s);
    else if (strncmp(s->guid, PLANT_GUID, sizeof s->guid) != 0) snprintf(why, n, "GUID of another build");
    else if ((unsigned int)s->mode >= FI_N_MODES || !(FI_STATE & (1u << s->mode)))
        snprintf(why, n, "invalid mode %d", (int)s->mode);
    else return 0;
    return 1;
}

/* 1 when `state` is one of this FMU's snapshots, else logs (`prefix` "*": the state argument
 * points to it). */
static int is_snapshot(FiInstance *c, const char *function, const char *prefix, const void *state)
{
    char why[96];
    if (!snapshot_problem((const FiSnapshot *)state, why, sizeof why)) return 1;
    fi_log(c, FI_ERROR, "%s: %s%s is not a state of this FMU (%s)", function, prefix, c->api->state_argument, why);
    return 0;
}

/* *state: a snapshot to overwrite, or NULL for a new one (NULL when neither works). */
static FiSnapshot *snapshot_for(FiInstance *c, const char *function, void **state)
{
    FiSnapshot *saved = (FiSnapshot *)*state;
    if (saved) return is_snapshot(c, function, "*", saved) ? saved : NULL;
    saved = (FiSnapshot *)c->api->allocate(c, sizeof *saved);
    if (!saved) fi_log(c, FI_ERROR, "%s: out of memory", function);
    return saved;
}

FiStatus fi_get_state(FiInstance *c, const char *function, void **state)
{
    FiSnapshot *saved;
    if (!fi_allowed(c, function, FI_STATE) || !fi_not_null(c, function, c->api->state_argument, state))
        return FI_ERROR;
    saved = snapshot_for(c, function, state);
    if (!saved) return FI_ERROR;
    memcpy(saved, &c->s, sizeof *saved);
    *state = saved;
    return FI_OK;
}

FiStatus fi_set_state(FiInstance *c, const char *function, const void *state)
{
    if (!fi_allowed(c, function, FI_STATE) || !fi_not_null(c, function, c->api->state_argument, state)
        || !is_snapshot(c, function, "", state)) return FI_ERROR;
    memcpy(&c->s, state, sizeof c->s);
    return FI_OK;
}

/* Allowed in every mode; a state that is not this FMU's is not freed. */
FiStatus fi_free_state(FiInstance *c, const char *function, void **state)
{
    FiSnapshot *saved;
    if (!c || !fi_not_null(c, function, c->api->state_argument, state)) return FI_ERROR;
    saved = (FiSnapshot *)*state;
    if (!saved) return FI_OK;
    if (!is_snapshot(c, function, "*", saved)) return FI_ERROR;
    saved->magic = 0;
    c->api->release(c, saved);
    *state = NULL;
    return FI_OK;
}

static int state_given(FiInstance *c, const char *function, const void *state)
{
    return fi_allowed(c, function, FI_STATE) && fi_not_null(c, function, c->api->state_argument, state)
        && is_snapshot(c, function, "", state);
}

FiStatus fi_serialized_size(FiInstance *c, const char *function, const void *state, size_t *size)
{
    if (!state_given(c, function, state) || !fi_not_null(c, function, "size", size)) return FI_ERROR;
    *size = sizeof(FiSnapshot);
    return FI_OK;
}

/* FNV-1a, 64 bits: enough to tell a damaged blob from a serialized state. */
static uint64_t checksum_of(const FiSnapshot *s)
{
    const unsigned char *p = (const unsigned char *)s;
    uint64_t hash = 14695981039346656037ull;
    size_t i;
    for (i = 0; i < sizeof *s; i++) {
        hash ^= p[i];
        hash *= 1099511628211ull;
    }
    return hash;
}

FiStatus fi_serialize(FiInstance *c, const char *function, const void *state, void *bytes, size_t size)
{
    FiSnapshot copy;
    if (!state_given(c, function, state) || !fi_not_null(c, function, "serializedState", bytes)) return FI_ERROR;
    if (size < sizeof copy) {
        fi_log(c, FI_ERROR, "%s: size %u is too small; a state needs %u bytes", function,
               (unsigned int)size, (unsigned int)sizeof copy);
        return FI_ERROR;
    }
    memcpy(&copy, state, sizeof copy);
    copy.checksum = 0;
    copy.checksum = checksum_of(&copy);
    memcpy(bytes, &copy, sizeof copy); /* the bytes may be unaligned: copy, never cast */
    return FI_OK;
}

FiStatus fi_deserialize(FiInstance *c, const char *function, const void *bytes, size_t size, void **state)
{
    FiSnapshot blob, *saved;
    uint64_t sum;
    char why[96] = "";
    if (!fi_allowed(c, function, FI_STATE) || !fi_not_null(c, function, "serializedState", bytes)
        || !fi_not_null(c, function, c->api->state_argument, state)) return FI_ERROR;
    if (size != sizeof blob) {
        snprintf(why, sizeof why, "size %u, expected %u", (unsigned int)size, (unsigned int)sizeof blob);
    } else {
        memcpy(&blob, bytes, sizeof blob);
        sum = blob.checksum;
        blob.checksum = 0;
        if (!snapshot_problem(&blob, why, sizeof why) && checksum_of(&blob) != sum)
            snprintf(why, sizeof why, "checksum mismatch");
    }
    if (why[0]) {
        fi_log(c, FI_ERROR, "%s: the bytes are not a state of this FMU (%s)", function, why);
        return FI_ERROR;
    }
    saved = snapshot_for(c, function, state);
    if (!saved) return FI_ERROR;
    memcpy(saved, &blob, sizeof *saved);
    *state = saved;
    return FI_OK;
}

/* ------------------------------------------------------------------ stepping */

/* The master's time must be the FMU's own time (up to float noise of a sum of steps). */
static int time_matches(double master, double own)
{
    return fabs(master - own) <= 1e-9 * fmax(1.0, fabs(own));
}

FiStatus fi_do_step(FiInstance *c, const char *function, double current_time, double step_size)
{
    double own;
    if (!fi_allowed(c, function, FI_STEP)) return FI_ERROR;
    own = plant_time(&c->s.model);
    if (!time_matches(current_time, own)) {
        fi_log(c, FI_ERROR, "%s: currentCommunicationPoint %.17g differs from the FMU time %.17g",
               function, current_time, own);
        return FI_ERROR;
    }
    if (plant_advance(&c->s.model, step_size)) return model_failed(c, function);
    return FI_OK;
}
