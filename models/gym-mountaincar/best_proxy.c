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
    const double t11 = 0.5;
    const double t15 = 0.69240561710907789;
    const double t16 = t9 * t15;
    const double t22 = -1.5;
    const double t23 = t4 + t11;
    const double t24 = -0.9517727321805356;
    const double t25 = t24 * t4;
    const double t26 = t4 - t25;
    const double t27 = t16 * t16;
    const double t28 = t27 + t23;
    const double t29 = sqrt(fabs(t26));
    const double t30 = sin(t29);
    const double t31 = t28 * t30;
    const double t32 = t22 + t31;
    const double t33 = t32 * t32 * t32;
    const double t34 = t33 * t33 * t33;
    return t34;
}
