! The slots' gather pass of the rates frame (sph_rates_body.inc): the neighbours' fields that
! the pair terms read, copied from their packed records (sph_particles: pair_fields) into the list
! slots, unit-stride for the pair pass. The generator writes the fields that the included terms
! read at the hook, and drops the whole pass where the table says direct_reads (2D).
! over a fluid-first list (g%fluid_first) slots 1..m_f hold the fluid neighbours: a binary
! search for the first wall slot; m_f = 0 (nothing known) over a list in sweep order
m_f = 0
if (g%fluid_first) then
  kf_lo = 1
  kf_hi = m + 1
  do while (kf_lo < kf_hi)
    kf_mid = (kf_lo + kf_hi) / 2
    if (kind(jl(kf_mid)) == kind_fluid) then
      kf_lo = kf_mid + 1
    else
      kf_hi = kf_mid
    end if
  end do
  m_f = kf_lo - 1
end if
! @slots-gather-begin (the generator drops this loop where the table says direct_reads)
! pass 1: the neighbours' fields that the terms read (the generator lists them), from
! their packed records
do k = 1, m
  j = jl(k)
  do a = 1, ndim
    n_vel(k, a) = pf(a, j)
  end do
  !@hook gather
end do
! the velocity that the viscous terms see and the fluid flag: for a known fluid neighbour its
! velocity and 1 (unit-stride copies instead of record loads), from the record otherwise
do k = m_f + 1, m
  j = jl(k)
  do a = 1, ndim
    n_vvisc(k, a) = pf(ndim + a, j)
  end do
  n_fluid(k) = pf(2 * ndim + pf_fluid, j)
end do
do a = 1, ndim
  n_vvisc(1:m_f, a) = n_vel(1:m_f, a)
end do
n_fluid(1:m_f) = 1.0_rk
! @slots-gather-end
