/*
 * model_interface.h: what the generic FMI 2.0 Co-Simulation wrapper (fmi2_cosimulation.c)
 * needs to know about a model. It is written once, by hand; a model provides it through a
 * generated "model_config.h" (written by plant/fmu_build.py from a plant.fmu_spec.ModelSpec).
 *
 * model_config.h must #include this file and the CasADi-generated header, then define:
 *
 *   MODEL_IDENTIFIER_STRING  "TiltRotorUAV"    the FMI modelIdentifier
 *   MODEL_GUID               "{...}"           must equal the guid of modelDescription.xml
 *   MODEL_N_X, MODEL_N_U, MODEL_N_P, MODEL_N_ACT, MODEL_N_OUTPUTS
 *                            sizes of x, u, p, act and the number of outputs
 *   MODEL_INNER_STEP         fixed internal step (s), a double literal
 *   MODEL_VR_OUTPUTS, MODEL_VR_INPUTS, MODEL_VR_PARAMETERS
 *                            first value reference of each group; a group's variables have
 *                            consecutive value references in table order
 *   MODEL_FN_INIT, MODEL_FN_STEP, MODEL_FN_ACTUATORS
 *                            names (bare identifiers) of the CasADi-generated functions
 *                              init(p) -> x0
 *                              step(x, u, p, dt) -> (x_next, act)
 *                              actuators(x, u, p) -> act
 *                            the wrapper uses <name>, <name>_work, <name>_checkout,
 *                            <name>_release, <name>_incref and <name>_decref
 *
 *   MODEL_N_ORDERED_PAIRS    number of entries of MODEL_ORDERED_PAIRS (0 if none)
 *
 * and the four tables
 *
 *   static const model_output_t       MODEL_OUTPUTS[MODEL_ARRAY_LEN(MODEL_N_OUTPUTS)];
 *   static const model_variable_t     MODEL_INPUTS[MODEL_ARRAY_LEN(MODEL_N_U)];
 *   static const model_variable_t     MODEL_PARAMETERS[MODEL_ARRAY_LEN(MODEL_N_P)];
 *   static const model_ordered_pair_t MODEL_ORDERED_PAIRS[MODEL_ARRAY_LEN(MODEL_N_ORDERED_PAIRS)];
 *
 * (an empty group still has one dummy entry, since C99 has no zero-length arrays).
 * MODEL_ORDERED_PAIRS lists parameter pairs that must satisfy p[lower] <= p[upper], such as a
 * saturation's lower and upper limit: fmi2ExitInitializationMode refuses parameters that break
 * one, and fmi2DeSerializeFMUstate a state of an initialized instance that breaks one.
 */
#ifndef MODEL_INTERFACE_H
#define MODEL_INTERFACE_H

/* Length of a C array holding n entries (at least 1). */
#define MODEL_ARRAY_LEN(n) ((n) > 0 ? (n) : 1)

/* Where an output's value comes from. */
typedef enum {
    MODEL_SOURCE_STATE = 0,    /* x[index] */
    MODEL_SOURCE_ACTUATOR = 1  /* act[index] */
} model_source_t;

/* One output variable. */
typedef struct {
    const char *name;
    const char *unit;          /* SI unit string, "" if none */
    model_source_t source;
    int index;                 /* into x or act */
} model_output_t;

/* One input or parameter: its start value and allowed range. */
typedef struct {
    const char *name;
    const char *unit;          /* SI unit string, "" if none */
    double start;
    int has_min;               /* 1: value must be >= min (> min if min_exclusive) */
    double min;
    int min_exclusive;
    int has_max;               /* 1: value must be <= max */
    double max;
} model_variable_t;

/* Two parameters that must satisfy p[lower] <= p[upper] (indices into MODEL_PARAMETERS). */
typedef struct {
    int lower;
    int upper;
} model_ordered_pair_t;

#endif /* MODEL_INTERFACE_H */
