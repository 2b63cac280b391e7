/* Rough core clock: a chain of dependent integer adds runs at most one add per cycle, so adds per
   second is a lower bound on the clock (equal to it when the loop issues one iteration per cycle).
   gcc -O2 -o /tmp/clock_loop docs/examples/clock_loop.c && /tmp/clock_loop */
#include <stdio.h>
#include <time.h>

int main(void) {
    struct timespec a, b;
    unsigned long x = 0;
    const long n = 2000000000L;
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (long i = 0; i < n; i++) __asm__ volatile("add $1, %0" : "+r"(x));
    clock_gettime(CLOCK_MONOTONIC, &b);
    double s = (b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec);
    printf("%.2f G dependent adds per second (x = %lu)\n", n / s / 1e9, x);
    return 0;
}
