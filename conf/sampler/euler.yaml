name: euler
steps: 200
