!> Order-independent sums of reals: each term is converted once to a 128-bit fixed-point
!> integer (quantum 2^-64), the integers are summed exactly, and the total is rounded once.
!>
!> Why: a sum over the fluid that spans ranks (the resolved stress of a row, the diagnostics)
!> must not depend on how the particles are split between ranks and threads, or a run on N
!> ranks would drift from the run on one. Integer addition is associative, so any order and any
!> split give the same bits; the result differs from a plain left-to-right sum only by round-off
!> (it is the exact sum of the terms truncated to 2^-64, rounded once).
!>
!> Across ranks a 128-bit total travels as three 42-bit limbs in int64 words, summed by
!> MPI_SUM without overflow for up to 2^21 ranks (exact_sum_reduce).
module sph_exact_sum
  use sph_kinds, only: wp
  use sph_transport, only: transport_t, transport_sum_int64
  use, intrinsic :: iso_fortran_env, only: int64
  implicit none
  private
  public :: fixed_kind, to_fixed, from_fixed, exact_sum_reduce

  integer, parameter :: fixed_kind = selected_int_kind(38)
  !> 2^64: the fixed-point quantum is 2^-64 (5.4e-20)
  real(wp), parameter :: fixed_scale = 2.0_wp**64, inv_fixed_scale = 2.0_wp**(-64)
  !> the largest |term| and |sum| held (2^62, 4.6e18), far above any physical sum here
  real(wp), parameter :: fixed_limit = 2.0_wp**62
  integer, parameter :: limb_bits = 42

contains

  !> The fixed-point integer of x (truncated toward zero below the quantum; clamped at the limit).
  elemental function to_fixed(x) result(q)
    real(wp), intent(in) :: x
    integer(fixed_kind) :: q
    q = int(max(-fixed_limit, min(fixed_limit, x)) * fixed_scale, fixed_kind)
  end function to_fixed

  !> The real nearest a fixed-point integer.
  elemental function from_fixed(q) result(x)
    integer(fixed_kind), intent(in) :: q
    real(wp) :: x
    x = real(q, wp) * inv_fixed_scale
  end function from_fixed

  !> q = the sum over the ranks of q (exact), element by element (n elements, any shape).
  subroutine exact_sum_reduce(t, n, q)
    type(transport_t), intent(in) :: t
    integer, intent(in) :: n
    integer(fixed_kind), intent(inout) :: q(n)
    integer(int64) :: limbs(3 * n)
    integer(fixed_kind) :: mask, rest
    integer :: k
    if (t%nranks <= 1) return
    mask = 2_fixed_kind**limb_bits - 1_fixed_kind
    do k = 1, size(q)
      limbs(3 * k - 2) = int(iand(q(k), mask), int64)
      rest = shifta(q(k), limb_bits)
      limbs(3 * k - 1) = int(iand(rest, mask), int64)
      limbs(3 * k) = int(shifta(rest, limb_bits), int64)
    end do
    call transport_sum_int64(t, limbs)
    do k = 1, size(q)
      q(k) = int(limbs(3 * k), fixed_kind) * 2_fixed_kind**(2 * limb_bits) &
           + int(limbs(3 * k - 1), fixed_kind) * 2_fixed_kind**limb_bits + int(limbs(3 * k - 2), fixed_kind)
    end do
  end subroutine exact_sum_reduce

end module sph_exact_sum
