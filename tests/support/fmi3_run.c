/* The FMI 3.0 counterpart of tools/fmi_host's fmi_run, for the valgrind test of
 * tests/test_binary.py (the Rust host speaks FMI 2.0 only): three rounds of instantiate
 * (logging on), initialise, `steps` steps of 1 ms with u[1] set and x read each step, an
 * FMU-state round trip (get, serialize, deserialize, set, free both) half-way, terminate and
 * free.
 *
 * Usage: fmi3_run <extracted FMU folder> <model identifier> <steps> <instantiationToken>
 * The value references are those of the test model's FMI 3.0 modelDescription, given by the
 * test: fmi3_run ... <vr of u> <vr of x> <elements of each>.
 *
 * The prototypes are written out here (FMI 3.0 standard, fmi3FunctionTypes.h) so that the
 * program needs nothing but a C compiler and libdl. */

#include <dlfcn.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *Instance;
typedef void *State;
typedef int Status;
typedef void (*LogMessage)(void *env, Status status, const char *category, const char *message);

typedef Instance (*InstantiateCoSimulation)(const char *, const char *, const char *, bool, bool, bool, bool,
                                            const uint32_t *, size_t, void *, LogMessage, void *);
typedef void (*FreeInstance)(Instance);
typedef Status (*EnterInit)(Instance, bool, double, double, bool, double);
typedef Status (*Plain)(Instance);
typedef Status (*DoStep)(Instance, double, double, bool, bool *, bool *, bool *, double *);
typedef Status (*SetFloat64)(Instance, const uint32_t *, size_t, const double *, size_t);
typedef Status (*GetFloat64)(Instance, const uint32_t *, size_t, double *, size_t);
typedef Status (*GetState)(Instance, State *);
typedef Status (*SetState)(Instance, State);
typedef Status (*StateSize)(Instance, State, size_t *);
typedef Status (*Serialize)(Instance, State, uint8_t *, size_t);
typedef Status (*Deserialize)(Instance, const uint8_t *, size_t, State *);

static size_t messages;

static void logger(void *env, Status status, const char *category, const char *message) {
    (void)env;
    (void)status;
    (void)category;
    (void)message;
    messages++;
}

static void *library;

static void *symbol(const char *name) {
    void *f = dlsym(library, name);
    if (!f) {
        fprintf(stderr, "fmi3_run: %s missing\n", name);
        exit(2);
    }
    return f;
}

#define CHECK(call, what)                                                   \
    do {                                                                    \
        Status s_ = (call);                                                 \
        if (s_ != 0) {                                                      \
            fprintf(stderr, "fmi3_run: %s returned %d\n", what, s_);        \
            exit(3);                                                        \
        }                                                                   \
    } while (0)

int main(int argc, char **argv) {
    if (argc != 8) {
        fprintf(stderr, "usage: fmi3_run folder identifier steps token vr_u vr_x n\n");
        return 1;
    }
    const char *folder = argv[1], *identifier = argv[2], *token = argv[4];
    long steps = strtol(argv[3], NULL, 10);
    uint32_t vr_u = (uint32_t)strtoul(argv[5], NULL, 10), vr_x = (uint32_t)strtoul(argv[6], NULL, 10);
    size_t n = (size_t)strtoul(argv[7], NULL, 10);

    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/x86_64-linux/%s.so", folder, identifier);
    snprintf(resources, sizeof resources, "%s/resources/", folder);
    library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "fmi3_run: %s\n", dlerror());
        return 2;
    }
    InstantiateCoSimulation instantiate = (InstantiateCoSimulation)symbol("fmi3InstantiateCoSimulation");
    FreeInstance free_instance = (FreeInstance)symbol("fmi3FreeInstance");
    EnterInit enter_init = (EnterInit)symbol("fmi3EnterInitializationMode");
    Plain exit_init = (Plain)symbol("fmi3ExitInitializationMode");
    Plain terminate = (Plain)symbol("fmi3Terminate");
    DoStep do_step = (DoStep)symbol("fmi3DoStep");
    SetFloat64 set_float64 = (SetFloat64)symbol("fmi3SetFloat64");
    GetFloat64 get_float64 = (GetFloat64)symbol("fmi3GetFloat64");
    GetState get_state = (GetState)symbol("fmi3GetFMUState");
    SetState set_state = (SetState)symbol("fmi3SetFMUState");
    GetState free_state = (GetState)symbol("fmi3FreeFMUState");
    StateSize state_size = (StateSize)symbol("fmi3SerializedFMUStateSize");
    Serialize serialize = (Serialize)symbol("fmi3SerializeFMUState");
    Deserialize deserialize = (Deserialize)symbol("fmi3DeserializeFMUState");

    double *u = calloc(n, sizeof *u), *x = calloc(n, sizeof *x);
    for (int round = 0; round < 3; round++) {
        char name[32];
        snprintf(name, sizeof name, "run%d", round);
        messages = 0;
        Instance c = instantiate(name, token, resources, false, true, false, false, NULL, 0, NULL, logger, NULL);
        if (!c) {
            fprintf(stderr, "fmi3_run: fmi3InstantiateCoSimulation returned NULL\n");
            return 3;
        }
        CHECK(enter_init(c, false, 0.0, 0.0, false, 0.0), "fmi3EnterInitializationMode");
        CHECK(exit_init(c), "fmi3ExitInitializationMode");
        const double h = 1e-3;
        for (long i = 0; i < steps; i++) {
            bool event, stop, early;
            double last;
            u[0] = (double)i * 1e-3;
            CHECK(set_float64(c, &vr_u, 1, u, n), "fmi3SetFloat64");
            CHECK(do_step(c, (double)i * h, h, true, &event, &stop, &early, &last), "fmi3DoStep");
            CHECK(get_float64(c, &vr_x, 1, x, n), "fmi3GetFloat64");
            if (i == steps / 2) {
                State state = NULL, copy = NULL;
                size_t size = 0;
                CHECK(get_state(c, &state), "fmi3GetFMUState");
                CHECK(state_size(c, state, &size), "fmi3SerializedFMUStateSize");
                uint8_t *bytes = malloc(size);
                CHECK(serialize(c, state, bytes, size), "fmi3SerializeFMUState");
                CHECK(deserialize(c, bytes, size, &copy), "fmi3DeserializeFMUState");
                CHECK(set_state(c, copy), "fmi3SetFMUState");
                CHECK(free_state(c, &state), "fmi3FreeFMUState");
                CHECK(free_state(c, &copy), "fmi3FreeFMUState");
                free(bytes);
            }
        }
        CHECK(terminate(c), "fmi3Terminate");
        free_instance(c);
        printf("round %d: x[1] = %.17g, %zu log messages\n", round, x[0], messages);
    }
    free(u);
    free(x);
    dlclose(library);
    return 0;
}
