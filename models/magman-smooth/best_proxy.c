/* magman_proxy: SNGP expression exported by casadi_sngp.export.to_c (C99). */
/* Inputs: x[i] is the value of variable i: x[0] = y, x[1] = v */
#include <math.h>

double magman_proxy(const double *x)
{
    const double t0 = x[0];
    const double t1 = 0.025000000000000001;
    const double t2 = t0 - t1;
    const double t3 = 40.0;
    const double t4 = t2 * t3;
    const double t5 = x[1];
    const double t6 = 0.0;
    const double t7 = t5 - t6;
    const double t8 = 2.5;
    const double t9 = t7 * t8;
    const double t10 = -1.0;
    const double t11 = 0.10000000000000001;
    const double t12 = 0.5;
    const double t13 = 2.0;
    const double t14 = -0.10000000000000001;
    const double t15 = sin(t9);
    const double t16 = t15 * t15 * t15;
    const double t17 = t15 + t16;
    const double t18 = t9 + t4;
    const double t19 = sqrt(fabs(t17));
    const double t20 = t17 * t4;
    const double t21 = sin(t19);
    const double t22 = sin(t18);
    const double t23 = t13 - t22;
    const double t24 = t10 + t23;
    const double t25 = t20 * t20;
    const double t26 = t25 * t21;
    const double t27 = t14 * t26;
    const double t28 = sin(t24);
    const double t29 = t27 - t12;
    const double t30 = t29 - t28;
    const double t31 = t30 - t11;
    const double t32 = t31 * t31;
    return t32;
}
