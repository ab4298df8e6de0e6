/*
 * The FMI instance layer of the plant, shared by the FMI 2 and FMI 3 wrappers: the mode
 * (state machine), logging with categories, argument checks (NULL arrays and pointers, unknown
 * and unsettable value references), get/set by value reference, the initial outputs, the FMU
 * state (get, set, free, serialize) and doStep's time check. It uses no FMI header: each
 * wrapper (fmi2_plant.c, fmi3_plant.c) maps its API's types and calls onto these functions and
 * supplies, in an FiApi, the few things that differ between the versions (logger, memory,
 * names in messages, the Boolean type). plant_model.c is the model; nothing here is physics.
 */
#ifndef FMI_INSTANCE_H
#define FMI_INSTANCE_H

#include <stddef.h>
#include <stdint.h>

/* The model: fmi_model.h names it (the plant's includes plant_model.h; another model of this
 * layer, the controller FMU's, ships its own fmi_model.h with the same interface). Found on the
 * include path, not beside this file, so that the FMU's own comes first. */
#include <fmi_model.h>

/* The values of fmi2Status and fmi3Status, OK .. Fatal: the wrappers cast (and check that). */
typedef enum { FI_OK = 0, FI_WARNING = 1, FI_DISCARD = 2, FI_ERROR = 3, FI_FATAL = 4 } FiStatus;

typedef enum {
    FI_MODE_INSTANTIATED, FI_MODE_INITIALIZATION, FI_MODE_STEPPING, FI_MODE_TERMINATED, FI_MODE_ERROR,
    FI_N_MODES
} FiMode;

/* Sets of modes, for fi_allowed. */
#define FI_INST (1u << FI_MODE_INSTANTIATED)
#define FI_INIT (1u << FI_MODE_INITIALIZATION)
#define FI_STEP (1u << FI_MODE_STEPPING)
#define FI_TERM (1u << FI_MODE_TERMINATED)
#define FI_ERR (1u << FI_MODE_ERROR)
#define FI_ANY (FI_INST | FI_INIT | FI_STEP | FI_TERM | FI_ERR)
#define FI_GET (FI_INIT | FI_STEP | FI_TERM | FI_ERR)
#define FI_SET (FI_INST | FI_INIT | FI_STEP)
#define FI_STATE (FI_INST | FI_INIT | FI_STEP | FI_TERM)

enum { FI_CAT_EVENTS, FI_CAT_WARNING, FI_CAT_ERROR, FI_CAT_ALL, FI_N_CATEGORIES };

/* The tag of an FMU state ("PSQS" in little-endian memory): every FMU-state function refuses
 * a snapshot whose tag, size, GUID or mode is not one of this build's, so that foreign memory
 * is neither restored, overwritten, serialized nor freed. */
#define FI_SNAPSHOT_MAGIC 0x53515350u

/* Everything an FMU state must restore: no pointers, so it serializes by copying. The
 * checksum, of the serialized bytes (FNV-1a over them with the checksum as 0), lets
 * DeserializeFMUState refuse damaged bytes; it is not checked in memory. */
typedef struct {
    uint32_t magic;
    uint32_t size;
    uint64_t checksum;
    char guid[64];
    FiMode mode;
    PlantModel model;
} FiSnapshot;

typedef struct FiInstance FiInstance;

/* What differs between FMI 2 and FMI 3, given by each wrapper. */
typedef struct {
    const char *step_mode_name;     /* "StepComplete" / "StepMode" */
    const char *real_type;          /* "Real" / "Float64", in messages */
    const char *integer_type;       /* "Integer" / "Int32" */
    const char *exit_initialization; /* "fmi2ExitInitializationMode", for the fixed-parameter message */
    const char *vr_argument;        /* "vr" / "valueReferences": argument names in messages */
    const char *values_argument;    /* "value" / "values" */
    const char *state_argument;     /* "FMUstate" / "FMUState" */
    int c99_boolean;                /* Boolean arrays hold bool (FMI 3), else int (FMI 2) */
    void (*log)(const FiInstance *c, FiStatus status, const char *category, const char *text);
    void *(*allocate)(const FiInstance *c, size_t size); /* zeroed, or NULL */
    void (*release)(const FiInstance *c, void *memory);
} FiApi;

/* The instance: the first member of each wrapper's own instance struct, which adds what its
 * FiApi functions need (the importer's callbacks). */
struct FiInstance {
    FiSnapshot s;
    const FiApi *api;
    char *name;
    int category_on[FI_N_CATEGORIES];
};

/* ------------------------------------------------------------------ instance */

/* 1 when `token` is this build's GUID; else a message for the importer in `text`. */
int fi_token_matches(const char *token, const char *function, const char *what, char *text, size_t size);

/* Set up a zeroed instance whose wrapper fields are filled in; FI_ERROR when out of memory. */
FiStatus fi_init(FiInstance *c, const FiApi *api, const char *function, const char *name, int logging_on);

/* Release the name and the instance itself (through c->api). NULL is ignored. */
void fi_free_instance(FiInstance *c);

/* ------------------------------------------------------------------ logging and checks */

/* Log in the category of `status` (events, warnings, errors) when that category is on. */
void fi_log(FiInstance *c, FiStatus status, const char *format, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

FiStatus fi_set_debug_logging(FiInstance *c, const char *function, int on, size_t n, const char *const categories[]);

/* 1 when c is not NULL and in one of `modes`; else logs (when it can) and gives 0. */
int fi_allowed(FiInstance *c, const char *function, unsigned int modes);

/* 1 when `pointer` is not NULL; else logs "<function>: argument <argument> is NULL" and gives
 * 0. Also 0 (silently) for a NULL instance, so that after a 1 the caller may use c. */
int fi_not_null(FiInstance *c, const char *function, const char *argument, const void *pointer);

/* FI_ERROR with "<function> is not supported (<why>)". */
FiStatus fi_unsupported(FiInstance *c, const char *function, const char *why);

/* ------------------------------------------------------------------ life cycle */

FiStatus fi_setup_experiment(FiInstance *c, const char *function, double start_time);
FiStatus fi_enter_initialization(FiInstance *c, const char *function);
FiStatus fi_exit_initialization(FiInstance *c, const char *function);
FiStatus fi_terminate(FiInstance *c, const char *function);
FiStatus fi_reset(FiInstance *c, const char *function);

/* ------------------------------------------------------------------ get and set */
/* nvr value references and n_values values (FMI 2 passes nvr for both: every variable is a
 * scalar). Boolean values are bool or int arrays, as FiApi.c99_boolean says. */

FiStatus fi_get_real(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                     double values[], size_t n_values);
FiStatus fi_get_integer(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                        int values[], size_t n_values);
FiStatus fi_get_boolean(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                        void *values, size_t n_values);
FiStatus fi_set_real(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                     const double values[], size_t n_values);
FiStatus fi_set_integer(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                        const int values[], size_t n_values);
FiStatus fi_set_boolean(FiInstance *c, const char *function, const unsigned int vr[], size_t nvr,
                        const void *values, size_t n_values);

/* Types the FMU has no variables of (String, Float32, ...), in `modes` (FI_GET or FI_SET): an
 * empty call is fine, anything else an error. */
FiStatus fi_no_variables(FiInstance *c, const char *function, unsigned int modes, const char *type,
                         const unsigned int vr[], size_t nvr, const void *values);

/* ------------------------------------------------------------------ FMU state */

FiStatus fi_get_state(FiInstance *c, const char *function, void **state);
FiStatus fi_set_state(FiInstance *c, const char *function, const void *state);
FiStatus fi_free_state(FiInstance *c, const char *function, void **state);
FiStatus fi_serialized_size(FiInstance *c, const char *function, const void *state, size_t *size);
FiStatus fi_serialize(FiInstance *c, const char *function, const void *state, void *bytes, size_t size);
FiStatus fi_deserialize(FiInstance *c, const char *function, const void *bytes, size_t size, void **state);

/* ------------------------------------------------------------------ stepping */

/* The master's time must be the FMU's own; then the model advances (Error mode on failure). */
FiStatus fi_do_step(FiInstance *c, const char *function, double current_time, double step_size);

#endif /* FMI_INSTANCE_H */
