/* The OpenCL C builtins our kernels call, for compiling them offline for a
 * GPU with no device library (scripts/gpu_resources.py): each an inline
 * function over a clang builtin that the AMDGPU and NVPTX backends lower to
 * instructions (llvm.sqrt, llvm.floor, llvm.exp2, llvm.log2), so that no
 * call is left that would hide the callee's registers. The vector types
 * and as_ casts are clang's own; -nogpulib leaves them to this file. */
#ifndef PR_GPU_BUILTINS_H
#define PR_GPU_BUILTINS_H

typedef unsigned char uchar;
typedef unsigned int uint;
typedef unsigned long ulong;
#define PR_VECTORS(t) \
    typedef t t##2 __attribute__((ext_vector_type(2))); \
    typedef t t##3 __attribute__((ext_vector_type(3))); \
    typedef t t##4 __attribute__((ext_vector_type(4))); \
    typedef t t##8 __attribute__((ext_vector_type(8))); \
    typedef t t##16 __attribute__((ext_vector_type(16)));
PR_VECTORS(float)
PR_VECTORS(double)
PR_VECTORS(int)
PR_VECTORS(long)
PR_VECTORS(uchar)
PR_VECTORS(char)
PR_VECTORS(uint)

#define as_int(x) __builtin_astype((x), int)
#define as_long(x) __builtin_astype((x), long)
#define as_float(x) __builtin_astype((x), float)
#define as_double(x) __builtin_astype((x), double)
#define as_int8(x) __builtin_astype((x), int8)
#define as_int16(x) __builtin_astype((x), int16)
#define as_long8(x) __builtin_astype((x), long8)
#define as_long16(x) __builtin_astype((x), long16)
#define as_float8(x) __builtin_astype((x), float8)
#define as_float16(x) __builtin_astype((x), float16)
#define as_double8(x) __builtin_astype((x), double8)
#define as_double16(x) __builtin_astype((x), double16)
#define convert_int(x) ((int)(x))
#define convert_long(x) ((long)(x))
#define convert_float(x) ((float)(x))
#define convert_double(x) ((double)(x))
#define convert_int8(x) __builtin_convertvector((x), int8)
#define convert_int16(x) __builtin_convertvector((x), int16)
#define convert_long8(x) __builtin_convertvector((x), long8)
#define convert_long16(x) __builtin_convertvector((x), long16)
#define convert_float8(x) __builtin_convertvector((x), float8)
#define convert_float16(x) __builtin_convertvector((x), float16)
#define convert_double8(x) __builtin_convertvector((x), double8)
#define convert_double16(x) __builtin_convertvector((x), double16)

#define PR_OVERLOAD __attribute__((overloadable, always_inline)) inline
#define PR_SCALAR(fn, f32, f64) \
    PR_OVERLOAD float fn(float x) { return f32(x); } \
    PR_OVERLOAD double fn(double x) { return f64(x); }
#define PR_VECTOR(fn, t, n) \
    PR_OVERLOAD t##n fn(t##n x) { t##n r; for (int i = 0; i < n; ++i) r[i] = fn(x[i]); return r; }
#define PR_MATH(fn, f32, f64) \
    PR_SCALAR(fn, f32, f64) \
    PR_VECTOR(fn, float, 8) PR_VECTOR(fn, float, 16) \
    PR_VECTOR(fn, double, 8) PR_VECTOR(fn, double, 16)
PR_MATH(sqrt, __builtin_sqrtf, __builtin_sqrt)
PR_MATH(floor, __builtin_floorf, __builtin_floor)
PR_MATH(exp2, __builtin_exp2f, __builtin_exp2)
PR_MATH(log2, __builtin_log2f, __builtin_log2)

/* OpenCL's clz is defined at 0 (the width), the builtin is not. */
PR_OVERLOAD ulong clz(ulong x) { return x ? (ulong)__builtin_clzl(x) : 64; }

/* One dimension of work-groups of PR_GPU_LOCAL_SIZE items, as the host launches. */
#ifndef PR_GPU_LOCAL_SIZE
#define PR_GPU_LOCAL_SIZE 64
#endif
#ifdef __AMDGCN__
PR_OVERLOAD size_t get_global_id(uint dim)
{
    return __builtin_amdgcn_workitem_id_x() + __builtin_amdgcn_workgroup_id_x() * PR_GPU_LOCAL_SIZE;
}
#else
PR_OVERLOAD size_t get_global_id(uint dim)
{
    return __nvvm_read_ptx_sreg_tid_x() + __nvvm_read_ptx_sreg_ctaid_x() * PR_GPU_LOCAL_SIZE;
}
#endif
PR_OVERLOAD int atomic_add(volatile __global int* p, int v)
{
    return __atomic_fetch_add(p, v, __ATOMIC_RELAXED);
}

#endif
