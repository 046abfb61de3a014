WAFT:
  MAX_DISP: 800
  LOSS: ['mixlap_40']
  ITERATIVE_MODULE:
    TASK: [delta]
