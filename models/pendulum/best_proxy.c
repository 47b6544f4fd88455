/* pendulum_proxy: SNGP expression exported by casadi_sngp.export.to_c (C99). */
/* Inputs: x[i] is the value of variable i: x[0] = alpha, x[1] = omega */
#include <math.h>

double pendulum_proxy(const double *x)
{
    const double t0 = x[0];
    const double t1 = 0.0;
    const double t2 = t0 - t1;
    const double t3 = 0.31830988618379069;
    const double t4 = t2 * t3;
    const double t5 = x[1];
    const double t6 = 0.0;
    const double t7 = t5 - t6;
    const double t8 = 0.033333333333333333;
    const double t9 = t7 * t8;
    const double t10 = -1.0;
    const double t11 = 1.0;
    const double t12 = 2.0;
    const double t13 = 3.0;
    const double t14 = sin(t9);
    const double t15 = t4 + t14;
    const double t16 = t14 - t15;
    const double t17 = t14 + t10;
    const double t18 = t11 + t17;
    const double t19 = sqrt(fabs(t16));
    const double t20 = sin(t4);
    const double t21 = t19 * t19 * t19;
    const double t22 = t18 * t9;
    const double t23 = t22 * t20;
    const double t24 = sqrt(fabs(t23));
    const double t25 = t21 + t24;
    const double t26 = sqrt(fabs(t21));
    const double t27 = t4 * t15;
    const double t28 = t10 - t27;
    const double t29 = t15 * t15 * t15;
    const double t30 = t25 * t25;
    const double t31 = t26 * t26 * t26;
    const double t32 = t13 - t28;
    const double t33 = t15 * t15;
    const double t34 = sqrt(fabs(t19));
    const double t35 = t12 + t33;
    const double t36 = t23 * t23 * t23;
    const double t37 = sqrt(fabs(t29));
    const double t38 = sin(t32);
    const double t39 = t13 - t38;
    const double t40 = sqrt(fabs(t34));
    const double t41 = sqrt(fabs(t37));
    const double t42 = sqrt(fabs(t36));
    const double t43 = t39 * t39;
    const double t44 = 62.753522548795431;
    const double t45 = t44 * t43;
    const double t46 = -2874.156802561105;
    const double t47 = t46 * t31;
    const double t48 = t45 + t47;
    const double t49 = 1369.7334164278941;
    const double t50 = t49 * t30;
    const double t51 = t48 + t50;
    const double t52 = -3368.9776249053166;
    const double t53 = t52 * t42;
    const double t54 = t51 + t53;
    const double t55 = -1374.9616598922692;
    const double t56 = t55 * t41;
    const double t57 = t54 + t56;
    const double t58 = 610.43658127808112;
    const double t59 = t58 * t35;
    const double t60 = t57 + t59;
    const double t61 = -355.95222862693993;
    const double t62 = t61 * t40;
    const double t63 = t60 + t62;
    const double t64 = -2049.8289363419135;
    const double t65 = t63 + t64;
    return t65;
}
