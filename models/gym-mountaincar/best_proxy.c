/* gym_mountaincar_proxy: SNGP expression exported by casadi_sngp.export.to_c (C99). */
/* Inputs: x[i] is the value of variable i: x[0] = position, x[1] = velocity */
#include <math.h>

double gym_mountaincar_proxy(const double *x)
{
    const double t0 = x[0];
    const double t1 = -0.29999999999999999;
    const double t2 = t0 - t1;
    const double t3 = 1.1111111111111112;
    const double t4 = t2 * t3;
    const double t5 = x[1];
    const double t6 = 0.0;
    const double t7 = t5 - t6;
    const double t8 = 14.285714285714285;
    const double t9 = t7 * t8;
    const double t11 = 1.0;
    const double t13 = 10.0;
    const double t15 = t9 + t11;
    const double t17 = 0.31570185956394597;
    const double t18 = -7.0;
    const double t19 = t18 * t4;
    const double t20 = t19 * t4;
    const double t21 = t20 - t17;
    const double t22 = sqrt(fabs(t15));
    const double t23 = t21 * t9;
    const double t25 = t23 * t23;
    const double t26 = t13 + t25;
    const double t28 = t22 * t4;
    const double t30 = t28 - t26;
    const double t31 = 0.00099006253615528715;
    const double t32 = sqrt(fabs(t30));
    const double t33 = t31 * t32;
    const double t34 = sqrt(fabs(t33));
    return t34;
}
