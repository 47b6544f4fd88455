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
    const double t11 = 3.0;
    const double t12 = 10.0;
    const double t13 = t9 * t9 * t9;
    const double t14 = t13 - t9;
    const double t15 = t14 * t14 * t14;
    const double t16 = t4 * t4;
    const double t17 = t16 * t16 * t16;
    const double t18 = 1000.0;
    const double t19 = t9 * t17;
    const double t20 = sqrt(fabs(t19));
    const double t21 = t11 * t20;
    const double t22 = t21 - t18;
    const double t23 = t15 * t15;
    const double t24 = 1.4142135623730951;
    const double t25 = t4 * t24;
    const double t26 = t23 + t12;
    const double t27 = t25 + t9;
    const double t28 = sqrt(fabs(t27));
    const double t29 = t22 - t28;
    const double t30 = t26 + t29;
    return t30;
}
