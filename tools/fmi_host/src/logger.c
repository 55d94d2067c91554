#include <stdarg.h>
#include <stdio.h>

/* Defined in Rust (src/lib.rs): receives each formatted message. */
extern void fmi_host_record(void *env, const char *instance, int status,
                            const char *category, const char *message);

/* An fmi2CallbackLogger: formats the printf-style message and passes it on. */
void fmi_host_logger(void *env, const char *instance, int status,
                     const char *category, const char *format, ...) {
    char message[4096];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    fmi_host_record(env, instance, status, category, message);
}
