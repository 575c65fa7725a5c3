/* HDF5 compound types for td_params (checkpoints, /parameters log), from the parameter table. */
#include <stddef.h>

#include "h5util.h"

/* The HDF5 type of a live row: doubles as doubles, integers and enums as native ints. */
hid_t td_h5_param_type(const td_param_info *info)
{
    return info->type == TD_PTYPE_DOUBLE ? H5T_NATIVE_DOUBLE : H5T_NATIVE_INT;
}

int td_h5_params_insert(hid_t c, size_t b)
{
    const td_param_info *t = td_param_table(NULL);
    for (int i = 0; i < td_param_n_live(); i++)
        if (H5Tinsert(c, t[i].name, b + t[i].offset, td_h5_param_type(&t[i])) < 0)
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
