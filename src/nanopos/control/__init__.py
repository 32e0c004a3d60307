"""Control: loop analysis, controllers, feedforward and iterative learning control."""
