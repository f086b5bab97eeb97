// The Fortran BLAS's sgemm (LP64), declared once for the stages that call it directly; the library that links it
// names the BLAS (model/, index/: the one libtorch and faiss load).
#pragma once

extern "C" {
// C := alpha * op(A) * op(B) + beta * C, column-major.
int sgemm_(const char* transa, const char* transb, const int* m, const int* n, const int* k, const float* alpha,
           const float* a, const int* lda, const float* b, const int* ldb, const float* beta, float* c, const int* ldc);
}
