link: {length: 0.3, radius: 0.02}
joints: [j1, j2]
angle: !degrees 90
