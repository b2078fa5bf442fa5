! The modified SPS's Shepard average of the strain rate (of the previous evaluation) over the
! fluid neighbours, the particle itself included (sph_turbulence):
!   <S>_i = (V_i W(0) S_i + sum_j V_j W_ij S_j) / (V_i W(0) + sum_j V_j W_ij),  j fluid
! A boundary particle keeps its own value.
! reads: n_vol, t_w, n_fluid, n_strain
! writes: strain_avg
!@ locals
real(rk) :: num_s, den_s, vol_j, l_num(lanes), l_den(lanes)
!@ start
! the particle itself is part of the kernel average
vol_j = vol(i) * real(ker%w0, rk)
num_s = vol_j * strain(i)
den_s = vol_j
!@ sums
l_num = 0.0_rk
l_den = 0.0_rk
l_num(1) = num_s
l_den(1) = den_s
!GCC$ novector
do k0 = 0, mp - lanes, lanes
  do l = 1, lanes
    k = k0 + l
    l_vj(l) = n_vol(k) * t_w(k) * n_fluid(k)
    l_num(l) = l_num(l) + l_vj(l) * n_strain(k)
    l_den(l) = l_den(l) + l_vj(l)
  end do
end do
num_s = sum(l_num(:))
den_s = sum(l_den(:))
!@ finish
strain_avg(i) = num_s / den_s
!@ finish_boundary
strain_avg(i) = strain(i)
