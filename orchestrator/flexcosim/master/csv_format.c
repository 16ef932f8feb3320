/* The CSV text of recorded rows, formatted in C: each double as Python's repr() writes it
 * (the shortest decimal that reads back to the same double, closest to it when several are
 * as short; exponent form below 1e-4 and from 1e16 on, "e-05"/"e+16" exponents of two digits
 * at least, "1.0", "-0.0", "inf", "-inf", "nan"), so that the text is byte-identical to the
 * Python writer's (flexcosim/master/result_files.py). The shortest digits come from the Ryu algorithm
 * (Ulf Adams, "Ryu: fast float-to-string conversion", PLDI 2018); its two tables of 128-bit
 * multipliers are computed exactly by flexcosim/master/compiled_core.py into csv_format_tables.h when the
 * library is built. See docs/cosimulation.md, "Result files".
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "csv_format_tables.h" /* FC_POW5_INV_SPLIT[342][2], FC_POW5_SPLIT[326][2] */

#define FC_POW5_INV_BITCOUNT 125
#define FC_POW5_BITCOUNT 125

typedef unsigned __int128 fc_u128;

static const char DIGIT_PAIRS[201] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
    "8081828384858687888990919293949596979899";

static uint32_t pow5bits(int32_t e) { return (uint32_t)(((e * 1217359) >> 19) + 1); }
static uint32_t log10_pow2(int32_t e) { return (uint32_t)((e * 78913) >> 18); }
static uint32_t log10_pow5(int32_t e) { return (uint32_t)((e * 732923) >> 20); }

static uint32_t pow5_factor(uint64_t value)
{
    uint32_t count = 0;
    while (value % 5 == 0) {
        value /= 5;
        count++;
    }
    return count;
}

static int multiple_of_pow5(uint64_t value, uint32_t p) { return pow5_factor(value) >= p; }
static int multiple_of_pow2(uint64_t value, uint32_t p) { return (value & ((1ull << p) - 1)) == 0; }

static uint64_t mul_shift(uint64_t m, const uint64_t *mul, int32_t j)
{
    fc_u128 b0 = (fc_u128)m * mul[0];
    fc_u128 b2 = (fc_u128)m * mul[1];
    return (uint64_t)(((b0 >> 64) + b2) >> (j - 64));
}

/* The shortest decimal digits (*digits * 10^*exponent) of a finite positive double. */
static void shortest(uint64_t mantissa, uint32_t biased, uint64_t *digits, int32_t *exponent)
{
    int32_t e2;
    uint64_t m2;
    if (biased == 0) {
        e2 = 1 - 1023 - 52 - 2;
        m2 = mantissa;
    } else {
        e2 = (int32_t)biased - 1023 - 52 - 2;
        m2 = (1ull << 52) | mantissa;
    }
    const int accept_bounds = (m2 & 1) == 0;
    const uint64_t mv = 4 * m2;
    const uint32_t mm_shift = mantissa != 0 || biased <= 1;
    uint64_t vr, vp, vm;
    int32_t e10;
    int vm_trailing_zeros = 0, vr_trailing_zeros = 0;
    if (e2 >= 0) {
        const uint32_t q = log10_pow2(e2) - (e2 > 3);
        e10 = (int32_t)q;
        const int32_t k = FC_POW5_INV_BITCOUNT + (int32_t)pow5bits((int32_t)q) - 1;
        const int32_t i = -e2 + (int32_t)q + k;
        vr = mul_shift(4 * m2, FC_POW5_INV_SPLIT[q], i);
        vp = mul_shift(4 * m2 + 2, FC_POW5_INV_SPLIT[q], i);
        vm = mul_shift(4 * m2 - 1 - mm_shift, FC_POW5_INV_SPLIT[q], i);
        if (q <= 21) {
            if (mv % 5 == 0)
                vr_trailing_zeros = multiple_of_pow5(mv, q);
            else if (accept_bounds)
                vm_trailing_zeros = multiple_of_pow5(mv - 1 - mm_shift, q);
            else
                vp -= multiple_of_pow5(mv + 2, q);
        }
    } else {
        const uint32_t q = log10_pow5(-e2) - (-e2 > 1);
        e10 = (int32_t)q + e2;
        const int32_t i = -e2 - (int32_t)q;
        const int32_t k = (int32_t)pow5bits(i) - FC_POW5_BITCOUNT;
        const int32_t j = (int32_t)q - k;
        vr = mul_shift(4 * m2, FC_POW5_SPLIT[i], j);
        vp = mul_shift(4 * m2 + 2, FC_POW5_SPLIT[i], j);
        vm = mul_shift(4 * m2 - 1 - mm_shift, FC_POW5_SPLIT[i], j);
        if (q <= 1) {
            vr_trailing_zeros = 1;
            if (accept_bounds)
                vm_trailing_zeros = mm_shift == 1;
            else
                --vp;
        } else if (q < 63) {
            vr_trailing_zeros = multiple_of_pow2(mv, q);
        }
    }
    int32_t removed = 0;
    uint32_t last_removed = 0;
    uint64_t output;
    if (vm_trailing_zeros || vr_trailing_zeros) {
        while (vp / 10 > vm / 10) {
            vm_trailing_zeros &= vm % 10 == 0;
            vr_trailing_zeros &= last_removed == 0;
            last_removed = (uint32_t)(vr % 10);
            vr /= 10;
            vp /= 10;
            vm /= 10;
            removed++;
        }
        if (vm_trailing_zeros) {
            while (vm % 10 == 0) {
                vr_trailing_zeros &= last_removed == 0;
                last_removed = (uint32_t)(vr % 10);
                vr /= 10;
                vp /= 10;
                vm /= 10;
                removed++;
            }
        }
        if (vr_trailing_zeros && last_removed == 5 && vr % 2 == 0)
            last_removed = 4; /* round half to even */
        output = vr + ((vr == vm && (!accept_bounds || !vm_trailing_zeros)) || last_removed >= 5);
    } else {
        int round_up = 0;
        if (vp / 100 > vm / 100) {
            round_up = vr % 100 >= 50;
            vr /= 100;
            vp /= 100;
            vm /= 100;
            removed += 2;
        }
        while (vp / 10 > vm / 10) {
            round_up = vr % 10 >= 5;
            vr /= 10;
            vp /= 10;
            vm /= 10;
            removed++;
        }
        output = vr + (vr == vm || round_up);
    }
    *digits = output;
    *exponent = e10 + removed;
}

/* One double as repr() writes it; returns the number of characters (at most 24). */
static size_t format_double(double value, char *out)
{
    uint64_t bits;
    memcpy(&bits, &value, sizeof bits);
    const int negative = (int)(bits >> 63);
    const uint64_t mantissa = bits & ((1ull << 52) - 1);
    const uint32_t biased = (uint32_t)((bits >> 52) & 0x7ff);
    char *p = out;
    if (biased == 0x7ff) {
        if (mantissa) {
            memcpy(p, "nan", 3);
            return 3;
        }
        if (negative)
            *p++ = '-';
        memcpy(p, "inf", 3);
        return (size_t)(p - out) + 3;
    }
    if (negative)
        *p++ = '-';
    if (biased == 0 && mantissa == 0) {
        memcpy(p, "0.0", 3);
        return (size_t)(p - out) + 3;
    }
    uint64_t digits;
    int32_t exponent;
    shortest(mantissa, biased, &digits, &exponent);
    char text[20];
    int n = 0;
    uint64_t d = digits;
    while (d >> 32) { /* 8 digits at a time in 32-bit arithmetic, as Ryu does */
        const uint64_t q = d / 100000000;
        uint32_t low = (uint32_t)(d - q * 100000000);
        d = q;
        for (int pair = 0; pair < 4; pair++) {
            memcpy(text + 18 - n, DIGIT_PAIRS + 2 * (low % 100), 2);
            low /= 100;
            n += 2;
        }
    }
    uint32_t rest = (uint32_t)d;
    while (rest >= 100) {
        memcpy(text + 18 - n, DIGIT_PAIRS + 2 * (rest % 100), 2);
        rest /= 100;
        n += 2;
    }
    if (rest >= 10) {
        memcpy(text + 18 - n, DIGIT_PAIRS + 2 * rest, 2);
        n += 2;
    } else {
        text[19 - n++] = (char)('0' + rest);
    }
    const char *first = text + 20 - n;
    const int decpt = n + exponent; /* value = 0.DIGITS x 10^decpt */
    if (decpt <= -4 || decpt > 16) {
        *p++ = first[0];
        if (n > 1) {
            *p++ = '.';
            memcpy(p, first + 1, (size_t)(n - 1));
            p += n - 1;
        }
        int e = decpt - 1;
        *p++ = 'e';
        *p++ = e < 0 ? '-' : '+';
        if (e < 0)
            e = -e;
        if (e >= 100)
            *p++ = (char)('0' + e / 100);
        *p++ = (char)('0' + e / 10 % 10);
        *p++ = (char)('0' + e % 10);
    } else if (decpt <= 0) {
        *p++ = '0';
        *p++ = '.';
        for (int z = 0; z < -decpt; z++)
            *p++ = '0';
        memcpy(p, first, (size_t)n);
        p += n;
    } else if (decpt < n) {
        memcpy(p, first, (size_t)decpt);
        p += decpt;
        *p++ = '.';
        memcpy(p, first + decpt, (size_t)(n - decpt));
        p += n - decpt;
    } else {
        memcpy(p, first, (size_t)n);
        p += n;
        for (int z = n; z < decpt; z++)
            *p++ = '0';
        *p++ = '.';
        *p++ = '0';
    }
    return (size_t)(p - out);
}

/* n_rows rows of width doubles as CSV lines into text (room for n_rows * (25 width + 1)
 * characters, see FC_CSV_ROOM); returns the number of characters written. */
size_t fc_format_csv(const double *rows, long long n_rows, size_t width, char *text)
{
    char *p = text;
    for (long long r = 0; r < n_rows; r++) {
        const double *row = rows + (size_t)r * width;
        for (size_t c = 0; c < width; c++) {
            p += format_double(row[c], p);
            *p++ = c + 1 < width ? ',' : '\n';
        }
    }
    return (size_t)(p - text);
}
