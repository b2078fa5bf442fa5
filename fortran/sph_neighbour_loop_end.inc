! Closes the sweep opened by sph_neighbour_loop_begin.inc.
      end do
    end do
  end do
end do
