/* HDF5 compound types for td_params (checkpoints, /parameters log). */
#include <stddef.h>

#include "h5util.h"

_Static_assert(sizeof(td_integrator) == sizeof(int), "integrator stored as a native int");

const char *const td_h5_params_members[] = {
    "p0", "kA", "kP", "v", "Dr", "l_T1", "t1_new_length", "shear_rate", "dt", "zeta",
    "motility_weight_sum", "max_move_fraction", "max_substeps", "integrator", NULL};

int td_h5_params_insert(hid_t c, size_t b)
{
    struct {
        const char *name;
        size_t off;
        hid_t type;
    } f[] = {
        {"p0", offsetof(td_params, p0), H5T_NATIVE_DOUBLE},
        {"kA", offsetof(td_params, kA), H5T_NATIVE_DOUBLE},
        {"kP", offsetof(td_params, kP), H5T_NATIVE_DOUBLE},
        {"v", offsetof(td_params, v), H5T_NATIVE_DOUBLE},
        {"Dr", offsetof(td_params, Dr), H5T_NATIVE_DOUBLE},
        {"l_T1", offsetof(td_params, l_T1), H5T_NATIVE_DOUBLE},
        {"t1_new_length", offsetof(td_params, t1_new_length), H5T_NATIVE_DOUBLE},
        {"shear_rate", offsetof(td_params, shear_rate), H5T_NATIVE_DOUBLE},
        {"dt", offsetof(td_params, dt), H5T_NATIVE_DOUBLE},
        {"zeta", offsetof(td_params, zeta), H5T_NATIVE_DOUBLE},
        {"motility_weight_sum", offsetof(td_params, motility_weight_sum), H5T_NATIVE_DOUBLE},
        {"max_move_fraction", offsetof(td_params, max_move_fraction), H5T_NATIVE_DOUBLE},
        {"max_substeps", offsetof(td_params, max_substeps), H5T_NATIVE_INT},
        {"integrator", offsetof(td_params, integrator), H5T_NATIVE_INT},
    };
    for (size_t i = 0; i < sizeof f / sizeof f[0]; i++)
        if (H5Tinsert(c, f[i].name, b + f[i].off, f[i].type) < 0)
            return -1;
    return 0;
}

hid_t td_h5_param_row_type(void)
{
    hid_t c = H5Tcreate(H5T_COMPOUND, sizeof(td_h5_param_row));
    hid_t s = H5Tcopy(H5T_C_S1);
    if (c < 0 || s < 0)
        goto fail;
    H5Tset_size(s, sizeof(((td_h5_param_row *)0)->source));
    H5Tset_strpad(s, H5T_STR_NULLTERM);
    if (H5Tinsert(c, "step", offsetof(td_h5_param_row, step), H5T_NATIVE_INT64) < 0 ||
        H5Tinsert(c, "time", offsetof(td_h5_param_row, time), H5T_NATIVE_DOUBLE) < 0 ||
        H5Tinsert(c, "source", offsetof(td_h5_param_row, source), s) < 0 ||
        td_h5_params_insert(c, offsetof(td_h5_param_row, p)) < 0)
        goto fail;
    H5Tclose(s);
    return c;
fail:
    if (s >= 0)
        H5Tclose(s);
    if (c >= 0)
        H5Tclose(c);
    return -1;
}
