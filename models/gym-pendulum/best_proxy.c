/* gym_pendulum_proxy: SNGP expression exported by casadi_sngp.export.to_c (C99). */
/* Inputs: x[i] is the value of variable i: x[0] = theta, x[1] = theta_dot */
#include <math.h>

double gym_pendulum_proxy(const double *x)
{
    const double t0 = x[0];
    const double t1 = 0.0;
    const double t2 = t0 - t1;
    const double t3 = 0.31830988618379069;
    const double t4 = t2 * t3;
    const double t5 = x[1];
    const double t6 = 0.0;
    const double t7 = t5 - t6;
    const double t8 = 0.125;
    const double t9 = t7 * t8;
    const double t10 = 3.0;
    const double t11 = t4 + t9;
    const double t12 = sin(t9);
    const double t13 = t11 * t10;
    const double t14 = t12 - t13;
    const double t15 = sqrt(fabs(t12));
    const double t16 = sqrt(fabs(t15));
    const double t17 = sqrt(fabs(t16));
    const double t18 = t4 * t17;
    const double t19 = t18 * t18;
    const double t20 = sqrt(fabs(t14));
    const double t21 = sin(t19);
    const double t22 = sqrt(fabs(t20));
    const double t23 = t21 - t22;
    const double t24 = sin(t23);
    const double t25 = t24 * t24 * t24;
    return t25;
}
