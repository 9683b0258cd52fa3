/* The FMI 2.0 logger callback handed to the FMU. It is variadic in C (the message is a
 * printf format), which Rust cannot define on stable, so it lives here: it formats the
 * message and passes the text to a plain Rust function, fmi2_import_log_sink (lib.rs). */

#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* What the sink receives besides the text; lib.rs has the same values. */
enum {
    FMI2_IMPORT_FORMATTED = 0,  /* the whole formatted message */
    FMI2_IMPORT_TRUNCATED = 1,  /* no memory for a long message: its first part */
    FMI2_IMPORT_UNFORMATTED = 2 /* vsnprintf failed: the format itself */
};

void fmi2_import_log_sink(void *env, const char *instance, int status, const char *category,
                          const char *message, size_t len, int outcome);

/* The stack buffer covers the usual one-line message without a malloc. */
#define FMI2_IMPORT_STACK_MESSAGE 512

/* fmi2Status is a C enum, so it arrives as an int. */
void fmi2_import_logger(void *env, const char *instance, int status, const char *category,
                        const char *message, ...) {
    char stack[FMI2_IMPORT_STACK_MESSAGE];
    char *buffer = stack;
    size_t size = sizeof stack;
    int outcome = FMI2_IMPORT_FORMATTED;
    va_list args, probe;
    int needed, written;

    if (message == NULL) {
        fmi2_import_log_sink(env, instance, status, category, NULL, 0, FMI2_IMPORT_FORMATTED);
        return;
    }
    va_start(args, message);
    /* The first pass only measures; it consumes its own copy of the arguments. */
    va_copy(probe, args);
    needed = vsnprintf(NULL, 0, message, probe);
    va_end(probe);
    if (needed < 0) {
        va_end(args);
        fmi2_import_log_sink(env, instance, status, category, message, strlen(message), FMI2_IMPORT_UNFORMATTED);
        return;
    }
    if ((size_t)needed >= size) {
        char *heap = malloc((size_t)needed + 1);
        if (heap != NULL) {
            buffer = heap;
            size = (size_t)needed + 1;
        } else {
            outcome = FMI2_IMPORT_TRUNCATED;
        }
    }
    written = vsnprintf(buffer, size, message, args);
    va_end(args);
    if (written < 0) {
        fmi2_import_log_sink(env, instance, status, category, message, strlen(message), FMI2_IMPORT_UNFORMATTED);
    } else {
        size_t len = (size_t)written;
        if (len >= size) {
            /* The same arguments give the same length; if not, report the cut, never hide it. */
            len = size - 1;
            outcome = FMI2_IMPORT_TRUNCATED;
        }
        fmi2_import_log_sink(env, instance, status, category, buffer, len, outcome);
    }
    if (buffer != stack) {
        free(buffer);
    }
}
