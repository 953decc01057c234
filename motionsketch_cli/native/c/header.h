/* What every library of the native terms starts with: the C library's headers, and the
   constants sympy's C printer names in a generated table. */
#include <math.h>
#include <stdint.h>
#include <string.h>
#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif
#ifndef M_E
#define M_E 2.71828182845904523536
#endif
