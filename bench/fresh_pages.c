/* The cost of fresh memory: mmap an anonymous region, write one byte per 4 KiB page (every
   write takes a page fault, which zeroes the page; on a virtual machine the host may first
   have to back it), then write the whole region again (now mapped: the plain write cost),
   munmap. Repeated; median over reps.
   Build: gcc -O2 -fopenmp fresh_pages.c -o fresh_pages
   Run:   OMP_NUM_THREADS=2 ./fresh_pages [MiB=1024] [reps=5]
   Prints one line "fresh ... us per page ..." (bench/compare.py reads it). */
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>

static int cmp(const void *x, const void *y) {
  double a = *(const double *)x, b = *(const double *)y;
  return (a > b) - (a < b);
}

int main(int argc, char **argv) {
  size_t mib = argc > 1 ? (size_t)atol(argv[1]) : 1024;
  int reps = argc > 2 ? atoi(argv[2]) : 5;
  if (mib == 0 || reps <= 0) {
    fprintf(stderr, "usage: fresh_pages [MiB > 0] [reps > 0]\n");
    return 2;
  }
  size_t n = mib << 20, pages = n >> 12;
  double *tf = malloc(sizeof(double) * reps), *tw = malloc(sizeof(double) * reps);
  for (int r = 0; r < reps; r++) {
    char *p = mmap(0, n, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (p == MAP_FAILED) {
      perror("mmap");
      return 1;
    }
    double t0 = omp_get_wtime();
#pragma omp parallel for schedule(static)
    for (size_t i = 0; i < pages; i++) p[i << 12] = 1;
    double t1 = omp_get_wtime();
#pragma omp parallel for schedule(static)
    for (size_t i = 0; i < pages; i++) memset(p + (i << 12), 2, 4096);
    double t2 = omp_get_wtime();
    tf[r] = t1 - t0;
    tw[r] = t2 - t1;
    munmap(p, n);
  }
  qsort(tf, reps, sizeof(double), cmp);
  qsort(tw, reps, sizeof(double), cmp);
  int th = omp_get_max_threads();
  printf("threads=%d region=%zu MiB reps=%d\n", th, mib, reps);
  printf("fresh  median %.3f s (%.2f us per page per thread; best %.3f s, worst %.3f s)\n",
         tf[reps / 2], tf[reps / 2] * th / pages * 1e6, tf[0], tf[reps - 1]);
  printf("mapped median %.3f s (writing the same region again)\n", tw[reps / 2]);
  return 0;
}
