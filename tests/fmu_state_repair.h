/* For the hostile hosts of tests/ (fmu_abuse.c, fmu_fuzz.c): a serialized standalone FMU
 * state's header made to fit its body again (length and checksum, as adcosim_runtime.c
 * writes them), so that damaged bodies reach the reader's field checks. */
#ifndef FMU_STATE_REPAIR_H
#define FMU_STATE_REPAIR_H

#include <stddef.h>
#include <string.h>

/* the FMU's checksum (adcosim_runtime.c adc_checksum), to make damaged bodies that pass it */
static unsigned long long checksum(const unsigned char *data, size_t size) {
    unsigned long long a0 = 0x9e3779b97f4a7c15ULL ^ (unsigned long long)size, a1 = 0, b0 = 0, b1 = 0, w0, w1;
    size_t i = 0;
    for (; i + 16 <= size; i += 16) {
        memcpy(&w0, data + i, 8);
        memcpy(&w1, data + i + 8, 8);
        a0 += w0; b0 += a0;
        a1 += w1; b1 += a1;
    }
    if (i < size) {  /* the last 1..15 bytes, zero-padded */
        unsigned char tail[16] = {0};
        memcpy(tail, data + i, size - i);
        memcpy(&w0, tail, 8);
        memcpy(&w1, tail + 8, 8);
        a0 += w0; b0 += a0;
        a1 += w1; b1 += a1;
    }
    return a0 + 3 * a1 + 0x5851f42d4c957f2eULL * (b0 + b1);
}

#define HEADER 104
static void repair(unsigned char *blob, size_t n) {
    unsigned long long v[2];
    if (n < HEADER) return;
    v[0] = n - HEADER;
    v[1] = checksum(blob + HEADER, n - HEADER);
    memcpy(blob + 88, v, 16);
}

#endif
