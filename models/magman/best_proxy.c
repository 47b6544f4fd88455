/* magman_proxy: SNGP expression exported by casadi_sngp.export.to_c (C99). */
/* Inputs: x[i] is the value of variable i: x[0] = y, x[1] = v */
#include <math.h>

double magman_proxy(const double *x)
{
    const double t1 = 0.5;
    const double t2 = 1.0;
    const double t3 = 2.0;
    const double t4 = x[0];
    const double t5 = 0.025000000000000001;
    const double t6 = t4 - t5;
    const double t7 = 40.0;
    const double t8 = t6 * t7;
    const double t9 = x[1];
    const double t10 = 0.0;
    const double t11 = t9 - t10;
    const double t12 = 2.5;
    const double t13 = t11 * t12;
    const double t14 = t2 + t8;
    const double t15 = sqrt(fabs(t14));
    const double t16 = t15 + t8;
    const double t17 = t16 * t16;
    const double t18 = sqrt(fabs(t17));
    const double t19 = t15 * t15;
    const double t20 = t19 + t13;
    const double t21 = t18 + t3;
    const double t22 = sin(t20);
    const double t23 = sqrt(fabs(t21));
    const double t24 = t23 * t23;
    const double t26 = t14 * t14;
    const double t27 = t24 - t26;
    const double t28 = t13 - t22;
    const double t29 = 0.0099667110793791851;
    const double t30 = t27 - t28;
    const double t31 = t8 - t28;
    const double t32 = t1 * t30;
    const double t33 = t29 * t31;
    const double t34 = t33 * t32;
    return t34;
}
