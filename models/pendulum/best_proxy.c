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
    const double t12 = 3.0;
    const double t13 = sin(t4);
    const double t14 = t9 + t9;
    const double t15 = t9 * t9;
    const double t16 = sqrt(fabs(t13));
    const double t17 = t15 - t16;
    const double t18 = t12 * t17;
    const double t19 = t4 * t4 * t4;
    const double t20 = t4 + t19;
    const double t21 = sin(t9);
    const double t22 = sqrt(fabs(t20));
    const double t23 = sin(t14);
    const double t24 = t21 + t4;
    const double t25 = t23 * t4;
    const double t26 = t18 * t18 * t18;
    const double t27 = sin(t24);
    const double t28 = t4 * t27;
    const double t29 = t15 - t26;
    const double t30 = t29 * t29;
    const double t31 = sqrt(fabs(t27));
    const double t32 = 0.70710678118654757;
    const double t33 = sqrt(fabs(t27));
    const double t34 = -0.8414709848078965;
    const double t35 = sin(t31);
    const double t36 = t34 + t25;
    const double t37 = sqrt(fabs(t36));
    const double t38 = t28 * t32;
    const double t39 = sqrt(fabs(t33));
    const double t40 = sqrt(fabs(t28));
    const double t41 = -1.8665632755462798;
    const double t42 = t41 * t30;
    const double t43 = 1887.1749901316307;
    const double t44 = t43 * t39;
    const double t45 = t42 + t44;
    const double t46 = -41.393517248281675;
    const double t47 = t46 * t29;
    const double t48 = t45 + t47;
    const double t49 = 961.3606051429532;
    const double t50 = t49 * t38;
    const double t51 = t48 + t50;
    const double t52 = -824.31129249043511;
    const double t53 = t52 * t22;
    const double t54 = t51 + t53;
    const double t55 = -3665.8594957829878;
    const double t56 = t55 * t35;
    const double t57 = t54 + t56;
    const double t58 = 1355.0100495651459;
    const double t59 = t58 * t40;
    const double t60 = t57 + t59;
    const double t61 = 391.8599970196463;
    const double t62 = t61 * t37;
    const double t63 = t60 + t62;
    const double t64 = -502.25207661722015;
    const double t65 = t63 + t64;
    return t65;
}
