!> What one OpenMP parallel region costs on this machine (fork, join, the implicit barrier), for
!> the 2D condition case's two-thread speed-up (docs/performance.md): 100 000 regions over a cheap
!> loop of 2 480 entries (the 2D case's particle count), split in halves (schedule static) and in
!> chunks of 32 handed out in turn (schedule(static, 32), the neighbour loops' split), and with a
!> max reduction. The two splits are two loops on purpose: with schedule(runtime) libgomp hands out
!> the chunks through its dynamic path, which doubles the cost it is meant to measure.
!>   gfortran -O2 -fopenmp tools/bench_omp_regions.f90 -o /tmp/bench_omp_regions
!>   OMP_NUM_THREADS=2 /tmp/bench_omp_regions; OMP_NUM_THREADS=1 /tmp/bench_omp_regions
program bench_omp_regions
  use omp_lib, only: omp_get_wtime
  implicit none
  integer, parameter :: n = 2480, regions = 100000
  integer :: i, k
  real(8) :: t0, x(n), s
  x = 1.0d0
  t0 = omp_get_wtime()
  do k = 1, regions
    !$omp parallel do schedule(static) default(shared) private(i)
    do i = 1, n
      x(i) = x(i) * 1.0000001d0
    end do
    !$omp end parallel do
  end do
  call report('halves (schedule static)', t0)
  t0 = omp_get_wtime()
  do k = 1, regions
    !$omp parallel do schedule(static, 32) default(shared) private(i)
    do i = 1, n
      x(i) = x(i) * 1.0000001d0
    end do
    !$omp end parallel do
  end do
  call report('chunks of 32 in turn (schedule(static, 32))', t0)
  s = 0.0d0
  t0 = omp_get_wtime()
  do k = 1, regions
    !$omp parallel do reduction(max: s) default(shared) private(i)
    do i = 1, n
      s = max(s, x(i))
    end do
    !$omp end parallel do
  end do
  call report('halves with a max reduction', t0)
  if (s < 1.0d0) print *, s     ! keeps the reduction
contains
  subroutine report(what, t_start)
    character(len=*), intent(in) :: what
    real(8), intent(in) :: t_start
    print '(a,a,f8.3,a)', what, ': ', 1d6 * (omp_get_wtime() - t_start) / regions, ' us per region'
  end subroutine report
end program bench_omp_regions
